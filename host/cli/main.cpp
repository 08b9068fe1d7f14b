// SPDX-License-Identifier: Apache-2.0
// sparkle — the command-line tool: a thin layer over the library (bake, inspect, export, check, render,
// devices).
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <iostream>
#include <limits>
#include <map>
#include <system_error>

#include "json_report.hpp"
#include "sparkle/baker.hpp"
#include "sparkle/bake_setup.hpp"
#include "sparkle/export.hpp"
#include "sparkle/glsl_shader.hpp"
#include "sparkle/lookup_check.hpp"
#include "sparkle/opencl_runtime.hpp"
#include "sparkle/flake_truth.hpp"
#include "sparkle/render.hpp"
#include "sparkle/version.hpp"

namespace {

using namespace sparkle;
namespace fs = std::filesystem;

std::atomic<bool> interrupted{false};
extern "C" void on_signal(int /*signal*/) { interrupted = true; }

// strerror's text, thread-safe.
std::string errno_text(int err) { return std::generic_category().message(err); }

int fail(const std::string& command, const std::string& message) {
    std::cerr << "sparkle " << command << ": error: " << message << "\n";
    return 2;
}

// A path option's value that starts with '-': CLI11 takes the next word as the value even when it
// is another option (`--config -q` read "-q" as a file), and "-" is no file either (standard
// input or output). `what` names what the option takes; "" when the value is fine.
std::string dash_value_problem(const std::string& option, const std::string& value, const std::string& what,
                               const std::string& why_not_stdio) {
    if (value == "-") return option + " = -: " + why_not_stdio + "; write ./- for a " + what + " named -";
    if (!value.empty() && value[0] == '-')
        return option + " needs a value (" + what + "), not the option " + value + "; write ./" + value + " for a " +
               what + " whose name starts with '-'";
    return "";
}

const char* kNoStdout = "a LUT cannot be written to standard output (it is written to a temporary file beside the "
                        "output and renamed into place)";

// The output folder must exist and take a new file, and the output path must not exist or be a
// regular file (the atomic rename would replace a FIFO, a device node or a symbolic link itself).
// Checked before any computation by creating and removing the temporary the write will use (the
// permission bits alone do not tell for root or read-only mounts); failures give the system's
// reason. Stale temporaries of this output (a killed bake's) are removed first.
std::string check_output(const std::string& path) {
    fs::path target(path);
    if (path.empty()) return "--output is empty: it must name the LUT file to write";
    std::string dash = dash_value_problem("--output", path, "file", kNoStdout);
    if (!dash.empty()) return dash;
    if (target.filename().empty()) return "--output = " + path + " names a folder, not a file";
    fs::path folder = target.has_parent_path() ? target.parent_path() : fs::path(".");
    std::error_code ec;
    if (fs::exists(folder, ec) && !fs::is_directory(folder, ec))
        return "--output = " + path + ": " + folder.string() + " is not a folder";
    if (!fs::is_directory(folder, ec)) return "--output = " + path + ": folder " + folder.string() + " does not exist";
    struct stat st;
    if (::lstat(path.c_str(), &st) == 0) {
        if (S_ISDIR(st.st_mode)) return "--output = " + path + " is a folder";
        if (!S_ISREG(st.st_mode))
            return "--output = " + path + " exists and is " + file_kind(st.st_mode) +
                   ", not a regular file: a bake only replaces a regular file (remove it or choose another path)";
    } else if (errno != ENOENT) {
        return "--output = " + path + ": " + errno_text(errno);
    }
    long name_max = ::pathconf(folder.c_str(), _PC_NAME_MAX);
    size_t name_length = target.filename().string().size();
    if (name_max > 0 && name_length > size_t(name_max))
        return "--output = " + path + ": cannot create a file in folder " + folder.string() + ": " +
               errno_text(ENAMETOOLONG) + " (the name has " + std::to_string(name_length) +
               " bytes, the folder allows " + std::to_string(name_max) + ")";
    remove_stale_temporaries(path);
    std::string probe = lut_temporary_path(path, getpid());
    int fd = ::open(probe.c_str(), O_CREAT | O_EXCL | O_WRONLY | O_CLOEXEC, 0644);
    if (fd < 0 && errno == EEXIST) {  // our PID in its name: a dead process's leftover
        ::unlink(probe.c_str());
        fd = ::open(probe.c_str(), O_CREAT | O_EXCL | O_WRONLY | O_CLOEXEC, 0644);
    }
    if (fd < 0) {
        int err = errno;
        if (err == EACCES || err == EPERM || err == EROFS || err == ENOENT)
            return "--output = " + path + ": folder " + folder.string() + " is not writable (" + errno_text(err) + ")";
        return "--output = " + path + ": cannot create a file in folder " + folder.string() + ": " + errno_text(err);
    }
    ::close(fd);
    ::unlink(probe.c_str());
    return "";
}

// On a terminal: a bar with percentage, throughput and ETA, redrawn in place. Otherwise (a log,
// a pipe): a plain line at most every 2 s, so short bakes print none. --quiet: nothing.
// Two phases on one line: the texels computed, then the file written (a large LUT's ZIP write
// takes about a third of the bake; the bar said "100 % ETA 0.0" all that time). On a pipe: a line
// every 2 s.
class ProgressBar {
public:
    // `command` and `unit` name the work in the lines: "bake" and "texels", "render" and "rows".
    ProgressBar(bool enabled, bool terminal, std::string command = "bake", std::string unit = "texels")
        : enabled_(enabled), terminal_(terminal), command_(std::move(command)), unit_(std::move(unit)),
          start_(Clock::now()) {}
    void update(size_t done, size_t total) {
        if (!enabled_) return;
        double t = seconds(start_);
        double frac = double(done) / total, rate = done / std::max(t, 1e-9);
        double eta = (total - done) / std::max(rate, 1e-9);
        if (terminal_) {
            std::fprintf(stderr, "\r%s %5.1f%% computed  %.3g %s/s  ETA %.1f s ", bar(frac).c_str(), 100 * frac, rate,
                         unit_.c_str(), eta);
        } else if (seconds(last_line_) >= 2.0 && done < total) {
            std::fprintf(stderr, "sparkle %s: %.1f%% of %zu %s, %.3g %s/s, ETA %.1f s\n", command_.c_str(), 100 * frac,
                         total, unit_.c_str(), rate, unit_.c_str(), eta);
            last_line_ = Clock::now();
        }
    }
    void writing(double frac, const std::string& path) {
        if (!enabled_) return;
        if (frac == 0) write_start_ = Clock::now();
        double t = seconds(write_start_), eta = frac > 0 ? t * (1 - frac) / frac : 0;
        if (terminal_) {
            std::fprintf(stderr, "\r%s %5.1f%% written to %s  ETA %.1f s      ", bar(frac).c_str(), 100 * frac,
                         path.c_str(), eta);
            if (frac >= 1) std::fputc('\n', stderr);
        } else if (seconds(last_line_) >= 2.0 && frac < 1) {
            std::fprintf(stderr, "sparkle %s: writing %s: %.1f%%, ETA %.1f s\n", command_.c_str(), path.c_str(),
                         100 * frac, eta);
            last_line_ = Clock::now();
        }
    }

private:
    using Clock = std::chrono::steady_clock;
    static double seconds(Clock::time_point since) {
        return std::chrono::duration<double>(Clock::now() - since).count();
    }
    static std::string bar(double frac) {
        const int width = 30;
        return "[" + std::string(size_t(frac * width), '#') + std::string(width - size_t(frac * width), ' ') + "]";
    }
    bool enabled_, terminal_;
    std::string command_, unit_;
    Clock::time_point start_, last_line_ = Clock::now(), write_start_ = Clock::now();
};

void add_bake_options(CLI::App& cmd, BakeConfig& config, std::map<std::string, std::vector<double>>& triplets) {
    for (const ParamSpec& s : param_specs()) {
        std::string name = std::string("--") + s.key;
        std::string help = std::string(s.help) + " [" + allowed_range(s) + "]";
        CLI::Option* opt = nullptr;
        switch (s.type) {
        case ParamType::Real: opt = cmd.add_option(name, config.*s.real_field, help); break;
        case ParamType::Integer: opt = cmd.add_option(name, config.*s.int_field, help); break;
        case ParamType::Choice: opt = cmd.add_option(name, config.*s.text_field, help); break;
        case ParamType::Triplet: {
            auto& v = triplets[s.key];
            const auto& d = config.*s.triplet_field;
            v.assign(d.begin(), d.end());
            opt = cmd.add_option(name, v, help)->expected(3)->type_name("R G B");
            break;
        }
        }
        opt->capture_default_str()->group(s.group);
        if (s.type != ParamType::Choice)
            opt->check(CLI::Validator(
                [](std::string& value) {
                    return value.empty() ? std::string("an empty value is not a number") : std::string();
                },
                "", "NotEmpty"));
    }
}

// Parameters from a TOML file under those given on the command line: each key of the file sets
// its parameter unless its option was given.
std::string merge_config_file(const CLI::App& cmd, const std::string& path, BakeConfig& config,
                              std::map<std::string, std::vector<double>>& triplets) {
    std::string dash = dash_value_problem("--config", path, "TOML file",
                                          "a configuration is not read from standard input");
    if (!dash.empty()) return dash;
    std::error_code ec;
    if (!fs::is_regular_file(path, ec)) return "--config = " + path + ": not a readable file";
    std::ifstream in(path);
    std::ostringstream text;
    if (!(in && text << in.rdbuf()) && fs::file_size(path, ec) != 0)
        return "--config = " + path + ": cannot read the file";
    BakeConfig from_file;
    std::vector<std::string> keys;
    try {
        from_file = config_from_toml(text.str(), BakeConfig{}, &keys);
    } catch (const std::exception& e) {
        return "--config = " + path + ": " + e.what() + " (the keys are the options of `sparkle bake --help`)";
    }
    for (const ParamSpec& s : param_specs()) {
        if (std::find(keys.begin(), keys.end(), s.key) == keys.end()) continue;
        if (cmd.get_option(std::string("--") + s.key)->count() > 0) continue;
        switch (s.type) {
        case ParamType::Real: config.*s.real_field = from_file.*s.real_field; break;
        case ParamType::Integer: config.*s.int_field = from_file.*s.int_field; break;
        case ParamType::Choice: config.*s.text_field = from_file.*s.text_field; break;
        case ParamType::Triplet: {
            const auto& v = from_file.*s.triplet_field;
            triplets[s.key].assign(v.begin(), v.end());
            break;
        }
        }
    }
    return "";
}

// `config` by value: the triplets are written into it through member pointers (which
// performance-unnecessary-value-param does not see).
int run_bake(BakeConfig config,  // NOLINT(performance-unnecessary-value-param)
             const std::map<std::string, std::vector<double>>& triplets, const std::string& output, BakeOptions options,
             bool quiet, bool json, LutCompression compression) {
    if (interrupted) return fail("bake", "interrupted; nothing was written");
    std::string dash = dash_value_problem("--kernel-dir", options.kernel_dir, "folder",
                                          "kernel sources are not read from standard input");
    if (!dash.empty()) return fail("bake", dash);
    for (const ParamSpec& s : param_specs())
        if (s.type == ParamType::Triplet) {
            const auto& v = triplets.at(s.key);
            if (v.size() != 3) return fail("bake", std::string("--") + s.key + " takes exactly 3 values (R G B)");
            std::copy(v.begin(), v.end(), (config.*s.triplet_field).begin());
        }
    std::string problem = check_output(output);
    if (!problem.empty()) return fail("bake", problem);

    ProgressBar bar(!quiet, isatty(STDERR_FILENO));
    options.progress = [&](size_t done, size_t total) { bar.update(done, total); };
    options.cancel = &interrupted;
    auto start = std::chrono::steady_clock::now();
    BakeReport report;
    Lut lut;
    try {
        lut = bake(config, options, &report);
    } catch (const InvalidConfigError& e) {  // the library's one validation of a configuration
        for (const auto& problem : e.problems()) std::cerr << "sparkle bake: error: " << problem << "\n";
        return 2;
    } catch (const std::exception& e) {
        for (const auto& w : report.warnings) std::cerr << "sparkle bake: warning: " << w << "\n";
        if (interrupted) return fail("bake", "interrupted; nothing was written");
        return fail("bake", e.what());
    }
    for (const auto& w : report.warnings) std::cerr << "sparkle bake: warning: " << w << "\n";
    if (interrupted) return fail("bake", "interrupted; nothing was written");
    try {
        bar.writing(0, output);
        write_lut(
            output, lut, &interrupted, [&](double frac) { bar.writing(frac, output); }, compression);
    } catch (const LutWriteCancelled&) {
        return fail("bake", "interrupted; nothing was written");
    } catch (const std::exception& e) {
        return fail("bake", "writing " + output + " failed: " + e.what() + "; nothing was written");
    }
    double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (json) {
        std::cout << cli::bake_json(output, lut, report, seconds).dump(2) << "\n";
        return 0;
    }
    if (quiet) return 0;
    config = lut.config;  // with --interp-tolerance, the grid the bake chose
    // The physical peaks (the stored N and mean are reduced by the air factors, docs/lut-format.md §5).
    double n_max = 0, f_max = 0;
    {
        const LutSampler sampler(lut);
        double l[3], v[3];
        for (int level = 0; level < config.levels; ++level)
            for (int k = 0; k < config.phi_d_res; ++k)
                for (int j = 0; j < config.theta_d_res; ++j)
                    for (int i = 0; i < config.theta_h_res; ++i) {
                        const TexelStats s = sampler.texel(level, k, j, i, l, v);
                        n_max = std::max(n_max, s.count);
                        f_max = std::max(f_max, s.mean[1]);
                    }
    }
    std::printf("wrote %s: %d x %d x %d (theta_h, theta_d, phi_d) x %d levels, %zu texels, %zu channels\n",
                output.c_str(), config.theta_h_res, config.theta_d_res, config.phi_d_res, config.levels,
                lut.texel_count(), channel_names().size());
    std::printf("paint: %s flakes, %s /mm^2, d = %s +- %s um, tilt %s deg, H = %s um, n = %s; "
                "source %s deg\n",
                config.flake_kind.c_str(), format_number(config.flake_density).c_str(),
                format_number(config.diameter_mean).c_str(), format_number(config.diameter_spread).c_str(),
                format_number(config.tilt_spread).c_str(), format_number(config.layer_thickness).c_str(),
                format_number(config.resin_index).c_str(), format_number(config.source_diameter).c_str());
    if (config.scene_distance_min > 0)
        std::printf("scene: %s .. %s m, view up to %s deg (levels cover the footprint stretch to %s deg), light up "
                    "to %s deg\n",
                    format_number(config.scene_distance_min).c_str(), format_number(config.scene_distance_max).c_str(),
                    format_number(config.scene_view_angle_max).c_str(),
                    format_number(std::min(config.scene_view_angle_max, kSceneStretchAngleMax)).c_str(),
                    format_number(config.scene_light_angle_max).c_str());
    std::printf("levels: footprint %.4g .. %.4g mm^2 (distance %.4g .. %.4g m at %s arcmin per pixel)\n",
                level_footprint(config, 0), level_footprint(config, config.levels - 1), level_distance(config, 0),
                level_distance(config, config.levels - 1), format_number(config.pixel_angle).c_str());
    std::printf("peak: flake BRDF <L>/E = %.4g /sr (green); max sparkle count N = %.4g\n", f_max, n_max);
    if (!lut.resolution_search.empty()) std::printf("grid: %s\n", lut.resolution_search.c_str());
    std::printf("time: %.3f s (%sshape table %.3f s while the programs build, all ready after %.3f s; "
                "kernels %.3f s)\n",
                seconds, lut.resolution_search.empty() ? "" : "the chosen grid's bake: ", report.setup_seconds,
                report.build_seconds, report.compute_seconds);
    for (const auto& d : report.devices)
        std::printf("device %d %s: %.1f%% of texels, %zu chunks, %.3g texels/s%s\n", d.index, d.name.c_str(),
                    100.0 * double(d.texels) / double(lut.texel_count()), d.chunks,
                    d.busy_seconds > 0 ? d.texels / d.busy_seconds : 0.0, d.error.empty() ? "" : " (failed)");
    return 0;
}

int run_devices(bool json) {
    std::vector<DeviceInfo> devices;
    try {
        devices = list_devices();
    } catch (const cl::Error& e) {
        return fail("devices", std::string("OpenCL error ") + std::to_string(e.err()) + " in " + e.what());
    }
    if (interrupted) return fail("devices", "interrupted");
    if (devices.empty())
        return fail("devices", "no OpenCL platform found (for the CPU install the Debian package pocl-opencl-icd)");
    if (json) {
        std::cout << cli::devices_json(devices).dump(2) << "\n";
        return 0;
    }
    for (const auto& d : devices)
        std::printf("%d: %s [%s] platform \"%s\", %u compute units, %.1f GiB, max alloc %.1f GiB, "
                    "fp64 %s, %s, driver %s\n",
                    d.index, d.name.c_str(), d.type.c_str(), d.platform.c_str(), d.compute_units,
                    d.global_memory / 1073741824.0, d.max_allocation / 1073741824.0, d.fp64 ? "yes" : "no",
                    d.version.c_str(), d.driver.c_str());
    return 0;
}

// Which law of the sum served each texel (the `method` channel): shares per level, and with
// `map_level` >= 0 that level's (theta_d rows x theta_h columns) map at phi_d slice `map_phi`.
int print_methods(const Lut& lut, int map_level, int map_phi) {
    const BakeConfig& c = lut.config;
    const char* names[3] = {"exact table", "Cornish-Fisher", "Gaussian"};
    const char letters[3] = {'E', 'C', 'G'};
    std::printf("sum law per texel (share of each level's texels):\n  level %12s %15s %9s\n", names[0], names[1],
                names[2]);
    size_t per_level = lut.texels_per_level();
    for (int level = 0; level < c.levels; ++level) {
        size_t counts[3] = {0, 0, 0};
        for (size_t t = 0; t < per_level; ++t) {
            int m = int(lut.value(SPK_CH_METHOD, level * per_level + t));
            if (m >= 0 && m < 3) ++counts[m];
        }
        std::printf("  %5d %11.1f%% %14.1f%% %8.1f%%\n", level, 100.0 * counts[0] / per_level,
                    100.0 * counts[1] / per_level, 100.0 * counts[2] / per_level);
    }
    if (map_level < 0) return 0;  // no --method-map (run_inspect checked the values)
    std::printf("method map, level %d, phi_d slice %d (E exact table, C Cornish-Fisher, G Gaussian; "
                "rows theta_d from 0, columns theta_h from 0):\n",
                map_level, map_phi);
    for (int j = 0; j < c.theta_d_res; ++j) {
        std::string row = "  ";
        for (int i = 0; i < c.theta_h_res; ++i) {
            int m = int(lut.value(SPK_CH_METHOD, lut.texel_index(map_level, map_phi, j, i)));
            row += m >= 0 && m < 3 ? letters[m] : '?';
        }
        std::printf("%s\n", row.c_str());
    }
    std::printf("source map, the same slice (s small-source formula, D disk integrated):\n");
    for (int j = 0; j < c.theta_d_res; ++j) {
        std::string row = "  ";
        for (int i = 0; i < c.theta_h_res; ++i)
            row += lut.value(SPK_CH_SOURCE, lut.texel_index(map_level, map_phi, j, i)) > 0.5f ? 'D' : 's';
        std::printf("%s\n", row.c_str());
    }
    return 0;
}

// Reads the LUT a subcommand works on; on failure reports it (as `command`, `interrupted` being
// the message for an interrupt) and returns false.
bool read_lut_for(const std::string& command, const std::string& path, const std::string& interrupted_text, Lut& lut) {
    try {
        lut = read_lut(path, &interrupted);
        return true;
    } catch (const LutReadCancelled&) {
        fail(command, interrupted_text);
    } catch (const std::exception& e) {
        fail(command, e.what());
    }
    return false;
}

// `map_given`: --method-map was given (`map_level`, any value, is then checked against the file).
int run_inspect(const std::string& path, bool config_only, bool map_given, int map_level, int map_phi, bool json) {
    Lut lut;
    if (!read_lut_for("inspect", path, "interrupted", lut)) return 2;
    if (map_given && (map_level < 0 || map_level >= lut.config.levels))
        return fail("inspect", "--method-map = " + std::to_string(map_level) + " is not a level: allowed 0.." +
                                   std::to_string(lut.config.levels - 1));
    if (map_given && (map_phi < 0 || map_phi >= lut.config.phi_d_res))
        return fail("inspect", "--phi-d = " + std::to_string(map_phi) + " is not a phi_d slice: allowed 0.." +
                                   std::to_string(lut.config.phi_d_res - 1));
    if (interrupted) return fail("inspect", "interrupted");
    if (config_only) {
        std::cout << to_toml(lut.config);
        return 0;
    }
    if (json) {
        std::cout << cli::inspect_json(path, lut).dump(2) << "\n";
        return 0;
    }
    const BakeConfig& c = lut.config;
    std::printf("%s: sparkle LUT format %d, written by %s on %s\n", path.c_str(), kLutFormatVersion,
                lut.software.c_str(), lut.devices.c_str());
    // The axes as docs/lut-format.md §3 states them: the refracted directions' angles, on nodes.
    const AxisDomain domain = axis_domain(c);
    const double deg = 180 / M_PI;
    std::printf("axes (refracted directions, texels on nodes, u = index / (res - 1)): theta_h' %d texels, "
                "theta_h' = %.4g deg u^%s\n",
                c.theta_h_res, domain.theta_h_max * deg, format_number(theta_h_warp(c)).c_str());
    std::printf("      theta_d' %d texels, theta_d' = asin(sin(%.4g deg u) / %s); phi_d' %d texels on [0, 180] deg%s\n",
                c.theta_d_res, domain.theta_d_air_max * deg, format_number(c.resin_index).c_str(), c.phi_d_res,
                c.phi_d_res == 1 ? " (one: dropped, at 90)" : "");
    if (c.scene_light_angle_max < 90 || c.scene_view_angle_max < 90)
        std::printf(
            "      domain: light up to %s deg, view up to %s deg from the normal (beyond: clamped and flagged)\n",
            format_number(c.scene_light_angle_max).c_str(), format_number(c.scene_view_angle_max).c_str());
    std::printf("      atlas %d x %d: x = i, y = (level * %d + k) * %d + j\n", c.theta_h_res,
                c.levels * c.phi_d_res * c.theta_d_res, c.phi_d_res, c.theta_d_res);
    std::printf("levels (footprint x4, distance x2 per level; %s arcmin pixels):\n",
                format_number(c.pixel_angle).c_str());
    for (int k = 0; k < c.levels; ++k)
        std::printf("  %2d: footprint %-10.4g mm^2  side %-8.4g mm  distance %-8.4g m\n", k, level_footprint(c, k),
                    std::sqrt(level_footprint(c, k)), level_distance(c, k));
    SourceQuadrature source = source_quadrature(c);
    size_t disk = 0, per_level = lut.texels_per_level();
    for (size_t t = 0; t < per_level; ++t) disk += lut.value(SPK_CH_SOURCE, t) > 0.5f;
    std::printf("source: %s deg disk, %s; disk integrated at %.1f%% of the angular texels\n",
                format_number(c.source_diameter).c_str(), source_method_text(source).c_str(), 100.0 * disk / per_level);
    std::printf("occlusion: %s\n",
                c.occlusion == "independent"
                    ? "independent: the way in and the way out to a flake attenuated independently, "
                      "e^-(tau_l + tau_v) z (Ershov et al. 1999; docs/model.md section 4)"
                    : "shared: the way in and the way out to a flake cross the same occluding flakes "
                      "(docs/model.md section 4); N counts visible sparkles");
    std::printf("sum: %s\n", lut.sum_method.c_str());
    if (!lut.resolution_search.empty()) std::printf("grid: %s\n", lut.resolution_search.c_str());
    if (int rc = print_methods(lut, map_given ? map_level : -1, map_phi)) return rc;
    std::printf("channels (FLOAT, as stored: N, mean, sparkle, var reduced by the air factors, docs/lut-format.md "
                "sec. 5):\n                           min            max\n");
    size_t plane = lut.texel_count();
    for (size_t ch = 0; ch < channel_names().size(); ++ch) {
        float lo = std::numeric_limits<float>::infinity(), hi = -lo;
        for (size_t t = 0; t < plane; ++t) {
            lo = std::min(lo, lut.value(int(ch), t));
            hi = std::max(hi, lut.value(int(ch), t));
        }
        std::printf("  %-14s %14.6g %14.6g\n", channel_names()[ch].c_str(), lo, hi);
    }
    std::printf("configuration:\n%s", to_toml(c).c_str());
    return 0;
}

// `sparkle check LUT`: the lookup error at random (light, view, level) points (issue 11).
int run_check(const std::string& path, size_t samples, uint64_t seed, double light_max, double view_max,
              double reference_tolerance, bool json) {
    if (samples < 3 || samples > 100000000)
        return fail("check", "--samples = " + std::to_string(samples) + " is not allowed: 3 .. 100000000");
    for (auto [name, value] : {std::pair{"--light-angle-max", light_max}, std::pair{"--view-angle-max", view_max}})
        if (value != -1 && !(value >= 1 && value <= 90))
            return fail("check", std::string(name) + " = " + format_number(value) +
                                     " is not allowed: must be 1 <= " + (name + 2) + " <= 90 (degrees)");
    if (reference_tolerance != 0 && !(reference_tolerance >= 0.001 && reference_tolerance < 1))
        return fail("check", "--reference-tolerance = " + format_number(reference_tolerance) +
                                 " is not allowed: must be 0 (the LUT's own) or 0.001 <= T < 1, as --tolerance");
    Lut lut;
    if (!read_lut_for("check", path, "interrupted", lut)) return 2;
    // Another domain than the LUT's scene: the points' only (docs/accuracy.md).
    LookupCheck check;
    try {
        check = check_lookup(lut, samples, seed, 0, reference_tolerance, light_max == -1 ? 0 : light_max,
                             view_max == -1 ? 0 : view_max);
    } catch (const std::exception& e) {
        return fail("check", e.what());
    }
    if (interrupted) return fail("check", "interrupted");
    if (json) {
        std::cout << cli::check_json(path, check).dump(2) << "\n";
        return 0;
    }
    std::printf("%s: the reference consumer's lookup at %zu random (light, view, level) points against the "
                "model at those exact directions (%.2f s setup, %.2f s check)\n",
                path.c_str(), check.points.size(), check.setup_seconds, check.check_seconds);
    const GridFigure figure = grid_figure(check);
    if (check.reference_tolerance != lut.config.tolerance)
        std::printf("reference: the model prepared with --tolerance %s (the LUT's: %s), so that the error also "
                    "counts the LUT's law of the sum\n",
                    format_number(check.reference_tolerance).c_str(), format_number(lut.config.tolerance).c_str());
    std::printf("largest 99th percentile up to %g deg (%zu points): %.3g (N %.3g, mean %.3g, var %.3g, quantiles "
                "%.3g; the figure --interp-tolerance meets); largest error there %.3g\n",
                kPeakFlankMaxAngle, figure.points, figure.worst, figure.p99[kCheckN], figure.p99[kCheckMean],
                figure.p99[kCheckVar], figure.p99[kCheckQuantiles], figure.worst_max);
    if (check.light_angle_max < 90 || check.view_angle_max < 90)
        std::printf("domain: light up to %s deg and view up to %s deg from the normal\n",
                    format_number(check.light_angle_max).c_str(), format_number(check.view_angle_max).c_str());
    if (lut.config.scene_light_angle_max < 90 || lut.config.scene_view_angle_max < 90)
        std::printf("the LUT's axes cover light up to %s deg and view up to %s deg from the normal; %zu of the "
                    "points lie beyond them (looked up clamped to the edge)\n",
                    format_number(lut.config.scene_light_angle_max).c_str(),
                    format_number(lut.config.scene_view_angle_max).c_str(), check.outside_domain);
    const char* units[kCheckQuantityCount] = {
        "relative; values below 1e-3 of the level's largest against that floor", "relative, worst of R, G, B",
        "relative, worst of R, G, B",
        "worst of the 20 over their sampled mean, as a fraction of the exact 0.1-0.9 spread"};
    for (int q = 0; q < kCheckQuantityCount; ++q) {
        std::printf("\nerror of %s (%s)\n  %-18s %7s %9s %9s %9s %9s\n", check_quantity_name(q), units[q], "region",
                    "points", "median", "p90", "p99", "max");
        for (const CheckRegion& r : check.regions)
            std::printf("  %-18s %7zu %9.2g %9.2g %9.2g %9.2g\n", r.name.c_str(), r.points, r.percentiles[q][0],
                        r.percentiles[q][1], r.percentiles[q][2], r.percentiles[q][3]);
    }
    return 0;
}

// `sparkle render LUT`: a painted object lit by the LUT's source, to a linear EXR and a display PNG
// (issue 12). The scene's keys: RenderScene (render.hpp), options and --scene TOML alike.
struct RenderRequest {
    std::string lut, output = "out/render.exr", png;
    std::vector<std::string> scene_paths;
    RenderScene scene;
    std::map<std::string, std::vector<double>> triplets;
    std::string backend = "consumer";  // consumer | glsl | flakes: what shades the sparkle term
    bool quiet = false;
};

// A folder of its own under TMPDIR (or /tmp), removed with everything in it at the end of scope.
struct ScratchFolder {
    std::string parent, path;
    int error = 0;  // errno of a failed mkdtemp
    ScratchFolder() {
        const char* tmp = std::getenv("TMPDIR");  // NOLINT(concurrency-mt-unsafe): read before any thread
        parent = tmp && *tmp ? tmp : "/tmp";
        std::string name = parent + "/sparkle-render-XXXXXX";
        if (mkdtemp(name.data())) path = name;
        else error = errno;
    }
    ScratchFolder(const ScratchFolder&) = delete;
    ScratchFolder& operator=(const ScratchFolder&) = delete;
    ~ScratchFolder() {
        std::error_code ec;
        if (!path.empty()) fs::remove_all(path, ec);
    }
};

void add_scene_options(CLI::App& cmd, RenderRequest& request) {
    for (const SceneParamSpec& s : scene_param_specs()) {
        const std::string name = std::string("--") + s.key;
        const std::string help = std::string(s.help) + (*s.unit ? std::string(" (") + s.unit + ")" : "");
        CLI::Option* opt = nullptr;
        RenderScene& scene = request.scene;
        switch (s.type) {
        case SceneParamType::Real: opt = cmd.add_option(name, scene.*s.real_field, help); break;
        case SceneParamType::Integer: opt = cmd.add_option(name, scene.*s.int_field, help); break;
        case SceneParamType::Choice: opt = cmd.add_option(name, scene.*s.text_field, help); break;
        case SceneParamType::Triplet: {
            auto& v = request.triplets[s.key];
            const auto& d = scene.*s.triplet_field;
            v.assign(d.begin(), d.end());
            opt = cmd.add_option(name, v, help)->expected(3)->type_name("X Y Z");
            break;
        }
        }
        opt->capture_default_str()->group("Scene");
    }
}

// The --scene files' keys under the options given on the command line.
std::string merge_scene_file(const CLI::App& cmd, const std::string& path, RenderRequest& request) {
    std::string dash = dash_value_problem("--scene", path, "TOML file", "a scene is not read from standard input");
    if (!dash.empty()) return dash;
    std::error_code ec;
    if (!fs::is_regular_file(path, ec)) return "--scene = " + path + ": not a readable file";
    std::ifstream in(path);
    std::ostringstream text;
    if (!(in && text << in.rdbuf()) && fs::file_size(path, ec) != 0)
        return "--scene = " + path + ": cannot read the file";
    RenderScene from_file;
    std::vector<std::string> keys;
    try {
        from_file = scene_from_toml(text.str(), RenderScene{}, &keys);
    } catch (const std::exception& e) {
        return "--scene = " + path + ": " + e.what();
    }
    for (const SceneParamSpec& s : scene_param_specs()) {
        if (std::find(keys.begin(), keys.end(), s.key) == keys.end()) continue;
        if (cmd.get_option(std::string("--") + s.key)->count() > 0) continue;
        switch (s.type) {
        case SceneParamType::Real: request.scene.*s.real_field = from_file.*s.real_field; break;
        case SceneParamType::Integer: request.scene.*s.int_field = from_file.*s.int_field; break;
        case SceneParamType::Choice: request.scene.*s.text_field = from_file.*s.text_field; break;
        case SceneParamType::Triplet: {
            const auto& v = from_file.*s.triplet_field;
            request.triplets[s.key].assign(v.begin(), v.end());
            break;
        }
        }
    }
    return "";
}

// check_output's message for another option than --output.
std::string check_output_as(const std::string& option, const std::string& path) {
    std::string problem = check_output(path);
    if (problem.rfind("--output", 0) == 0) problem.replace(0, 8, option);
    return problem;
}

int run_render(RenderRequest& request, bool json) {
    if (interrupted) return fail("render", "interrupted; nothing was written");
    for (const SceneParamSpec& s : scene_param_specs())
        if (s.type == SceneParamType::Triplet) {
            const auto& v = request.triplets.at(s.key);
            if (v.size() != 3) return fail("render", std::string("--") + s.key + " takes exactly 3 values");
            std::copy(v.begin(), v.end(), (request.scene.*s.triplet_field).begin());
        }
    const std::vector<std::string> errors = validate(request.scene);
    for (const std::string& e : errors) std::cerr << "sparkle render: error: " << e << "\n";
    if (!errors.empty()) return 2;
    std::string png = request.png;
    if (png.empty()) png = fs::path(request.output).replace_extension(".png").string();
    if (png == "none") png.clear();
    std::string problem = check_output(request.output);
    if (problem.empty() && !png.empty()) problem = check_output_as("--png", png);
    if (!problem.empty()) return fail("render", problem);
    std::error_code ec;
    if (!png.empty() && (png == request.output || fs::equivalent(png, request.output, ec)))
        return fail("render", "--png = " + png + " is --output too: the EXR and the PNG need two files");
    Lut lut;
    if (!read_lut_for("render", request.lut, "interrupted; nothing was written", lut)) return 2;
    const LutSampler sampler(std::move(lut));
    const RenderScene& scene = request.scene;
    ProgressBar bar(!request.quiet, isatty(STDERR_FILENO), "render", "rows");
    RenderOptions options;
    options.cancel = &interrupted;
    options.progress = [&](double frac) { bar.update(size_t(std::lround(frac * scene.height)), size_t(scene.height)); };
    // --backend glsl: the LUT exported as an engine takes it, uploaded into a headless GL context,
    // the sparkle term shaded by the compiled-in shaders/sparkle_lut.glsl.
    std::unique_ptr<GlslShader> shader;
    std::unique_ptr<ScratchFolder> scratch;
    std::string gl_renderer;
    if (request.backend == "glsl") {
        scratch = std::make_unique<ScratchFolder>();
        const ScratchFolder& textures = *scratch;
        if (textures.path.empty())
            return fail("render", "--backend glsl: cannot make a folder for the textures in " + textures.parent +
                                      " (TMPDIR): " + errno_text(textures.error) + "; nothing was written");
        try {
            export_engine_textures(sampler.lut(), textures.path + "/lut");
            shader = std::make_unique<GlslShader>(embedded_glsl_source(), textures.path + "/lut", false);
            gl_renderer = shader->renderer();
        } catch (const std::exception& e) {
            return fail("render", std::string("--backend glsl: the GLSL could not be run: ") + e.what() +
                                      "; nothing was written");
        }
    }
    const auto start = std::chrono::steady_clock::now();
    RgbImage image;
    std::vector<uint8_t> mask;
    double pass_seconds = 0;
    FlakeTruthImage truth;
    try {
        const SceneRenderer renderer(sampler, scene);
        if (request.backend == "flakes") {
            // The ground truth: the LUT's paint as explicit flakes fixed on the surface (its seed the scene's).
            FlakeTruthOptions truth_options;
            truth_options.seed = uint32_t(scene.seed);
            truth = render_flake_truth(renderer, sampler.lut().config, truth_options, options);
            image = std::move(truth.radiance);
            mask = truth.mask;
        } else {
            image = shader ? render_glsl(renderer, *shader, options, &mask, &pass_seconds)
                           : renderer.render(options, &mask);
        }
    } catch (const RenderCancelled&) {
        if (!request.quiet) std::fputc('\n', stderr);
        return fail("render", "interrupted; nothing was written");
    } catch (const GlslError& e) {
        if (!request.quiet) std::fputc('\n', stderr);
        return fail("render", std::string("--backend glsl: ") + e.what() + "; nothing was written");
    }
    if (!request.quiet && isatty(STDERR_FILENO)) std::fputc('\n', stderr);
    const double render_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    const DisplayImage display = tone_map(image, mask, scene.exposure, scene.display_scale);
    try {
        write_images(request.output, image, png, display.rgb);
    } catch (const std::exception& e) {
        return fail("render", std::string(e.what()) + "; nothing was written");
    }
    size_t object = 0, outside = 0;
    for (uint8_t m : mask) {
        object += m != 0;
        outside += m == 2;
    }
    // A scene-cut LUT seen beyond its angles: the sparkles there are its edge's (docs/lut-format.md §3).
    if (outside > 0 && !request.quiet)
        std::fprintf(stderr,
                     "sparkle render: warning: %zu of the %zu object pixels see the paint beyond the LUT's angular "
                     "domain (scene-light-angle-max %s, scene-view-angle-max %s): their statistics are those at its "
                     "edge; bake with the scene's largest angles to cover them\n",
                     outside, object, format_number(sampler.lut().config.scene_light_angle_max).c_str(),
                     format_number(sampler.lut().config.scene_view_angle_max).c_str());
    if (json) {
        nlohmann::json j = {{"lut", request.lut},
                            {"exr", request.output},
                            {"png", png},
                            {"width", scene.width},
                            {"height", scene.height},
                            {"object_pixels", object},
                            {"outside_lut_domain_pixels", outside},
                            {"display_scale", display.scale},
                            {"render_s", render_seconds},
                            {"backend", request.backend},
                            {"gl_renderer", gl_renderer},
                            {"glsl_pass_s", pass_seconds},
                            {"flake_candidates", truth.candidates},
                            {"flake_sparkles", truth.sparkle_total},
                            {"scene", to_toml(scene)}};
        std::cout << j.dump(2) << "\n";
    } else if (!request.quiet) {
        std::printf("%s: %d x %d, linear radiance per unit E-perp and steradian (%zu pixels see the %s), %.2f s\n",
                    request.output.c_str(), scene.width, scene.height, object, scene.object.c_str(), render_seconds);
        if (shader)
            std::printf("sparkle term: shaders/sparkle_lut.glsl on %s (the pass %.3f s), the LUT exported as an "
                        "engine uploads it\n",
                        gl_renderer.c_str(), pass_seconds);
        if (request.backend == "flakes")
            std::printf("flakes: explicit, fixed on the surface (seed %d): %ld tested, %ld sparkling, each through "
                        "its own occluders\n",
                        scene.seed, truth.candidates, truth.sparkle_total);
        if (!png.empty())
            std::printf("%s: display, radiance x %.4g (%s, x 2^%s EV), ACES filmic (Narkowicz 2015), sRGB\n",
                        png.c_str(), display.scale,
                        scene.display_scale > 0 ? "--display-scale" : "0.18 / the object's median luminance",
                        format_number(scene.exposure).c_str());
    }
    return 0;
}

// `sparkle export LUT -o DIR`: the engine textures of docs/lut-format.md §7 and §13.
int run_export(const std::string& path, const std::string& folder, const std::string& storage_name, double tolerance,
               bool split_layers, bool quiet, bool json) {
    if (folder.empty()) return fail("export", "-o is empty: it must name the folder to export into");
    std::string dash = dash_value_problem("-o", folder, "folder", "textures are written into a folder");
    if (!dash.empty()) return fail("export", dash);
    ExportOptions options;
    options.storage = storage_name == "half"    ? TextureStorage::Half
                      : storage_name == "float" ? TextureStorage::Float
                                                : TextureStorage::Auto;
    options.tolerance = tolerance;
    options.split_layers = split_layers;
    options.source = path;
    options.cancel = &interrupted;
    Lut lut;
    if (!read_lut_for("export", path, "interrupted; nothing was written", lut)) return 2;
    ExportReport report;
    try {
        report = export_engine_textures(lut, folder, options);
    } catch (const LutWriteCancelled&) {
        return fail("export", "interrupted; nothing was written");
    } catch (const std::invalid_argument& e) {
        return fail("export", e.what());
    } catch (const std::exception& e) {
        return fail("export", std::string(e.what()) + "; no file of " + folder + " was changed");
    }
    if (json) {
        std::cout << cli::export_json(report).dump(2) << "\n";
        return 0;
    }
    if (quiet) return 0;
    std::printf("%s: %zu files; each texture %d x %d pixels = %d layers of %d x %d (layer = level * %d + k)\n",
                folder.c_str(), report.files, report.width, report.layers * report.height, report.layers, report.width,
                report.height, lut.config.phi_d_res);
    std::printf("half-float error, worst texel per channel (tolerance %s):\n", format_number(report.tolerance).c_str());
    for (const ExportedTexture& t : report.textures) {
        std::string errors;
        for (const HalfError& e : t.errors) {
            char value[32] = "overflow";
            if (std::isfinite(e.max_error)) std::snprintf(value, sizeof value, "%.2g", e.max_error);
            errors += (errors.empty() ? "" : ", ") + e.channel + " " + value;
        }
        std::printf("  %-16s %-5s  %s\n", t.file.c_str(), t.half ? "half" : "float", errors.c_str());
    }
    std::printf("  %-16s shader parameters, layout and probe texels\n", kExportJsonName);
    return 0;
}

// `sparkle frobnicate`: CLI11 says only "A subcommand is required". The top-level options take
// no value, so the first word that is not an option is the subcommand.
// The subcommand a command line names ("" for none): for the prefix of its messages.
std::string subcommand_of(int argc, char** argv) {
    for (int i = 1; i < argc; ++i) {
        std::string word = argv[i];
        if (word == "bake" || word == "inspect" || word == "export" || word == "check" || word == "render" ||
            word == "devices")
            return word;
    }
    return "";
}

std::string unknown_subcommand(int argc, char** argv) {
    for (int i = 1; i < argc; ++i) {
        std::string word = argv[i];
        if (!word.empty() && word[0] == '-') continue;
        if (word == "bake" || word == "inspect" || word == "export" || word == "check" || word == "render" ||
            word == "devices")
            return "";
        return "unknown subcommand \"" + word +
               "\": allowed are bake, inspect, export, check, render and devices (see sparkle --help)";
    }
    return "";
}

// After CLI11 refused `bake`'s command line: a path option followed by another option (`-o -q`,
// `--kernel-dir --levels 2`) is told as a missing value rather than as CLI11's "argument not
// expected".
std::string missing_path_value(int argc, char** argv) {
    bool bake = false;
    for (int i = 1; i + 1 < argc; ++i) {
        std::string word = argv[i], next = argv[i + 1];
        bake = bake || word == "bake";
        if (!bake) continue;
        std::string option = word == "-o" ? "--output" : word;
        std::string problem;
        if (option == "--output") problem = dash_value_problem(option, next, "file", kNoStdout);
        if (option == "--config")
            problem = dash_value_problem(option, next, "TOML file", "a configuration is not read from standard input");
        if (option == "--kernel-dir")
            problem = dash_value_problem(option, next, "folder", "kernel sources are not read from standard input");
        if (!problem.empty()) return problem;
        // A numeric option whose value is missing (`--tilt-spread -q`, `--tilt-spread= -q`): CLI11
        // took the next option as its value and said "Could not convert: --tilt-spread = -q".
        std::string key = word.size() > 2 && word.back() == '=' ? word.substr(0, word.size() - 1) : word;
        for (const ParamSpec& s : param_specs()) {
            if (s.type == ParamType::Choice || key != std::string("--") + s.key) continue;
            char* end = nullptr;
            std::strtod(next.c_str(), &end);
            bool is_number = !next.empty() && end == next.c_str() + next.size();
            if (!next.empty() && next[0] == '-' && !is_number)
                return key + " needs a value (" + (s.type == ParamType::Integer ? "a whole number" : "a number") +
                       "), not the option " + next + ": allowed " + allowed_range(s);
        }
    }
    // `--tilt-spread=-q`: one word, the value not a number.
    for (int i = 1; i < argc; ++i) {
        std::string word = argv[i];
        size_t eq = word.find('=');
        if (word.rfind("--", 0) != 0 || eq == std::string::npos) continue;
        std::string key = word.substr(0, eq), value = word.substr(eq + 1);
        for (const ParamSpec& s : param_specs()) {
            if (s.type == ParamType::Choice || key != std::string("--") + s.key || value.empty()) continue;
            char* end = nullptr;
            std::strtod(value.c_str(), &end);
            if (end != value.c_str() + value.size())
                return key + " = " + value + ": \"" + value + "\" is not a number; allowed " + allowed_range(s);
        }
    }
    return "";
}

// main's body: everything but the last resort for exceptions.
int run_main(int argc, char** argv) {
    // First of all: from here on a SIGINT or SIGTERM is reported (a bake stops and writes nothing,
    // inspect stops reading) instead of killing the process silently with status 130.
    std::signal(SIGINT, on_signal);
    std::signal(SIGTERM, on_signal);
    // A file size limit (ulimit -f): the write then fails with EFBIG, reported and cleaned up like
    // a full disk, instead of SIGXFSZ killing the process and leaving its temporary file.
    std::signal(SIGXFSZ, SIG_IGN);

    std::string unknown = unknown_subcommand(argc, argv);
    if (!unknown.empty()) {
        std::cerr << "sparkle: error: " << unknown << "\n";
        return 2;
    }
    CLI::App app{"sparkle: bakes sparkle-statistics LUTs for metallic car paint (OpenCL)", "sparkle"};
    app.set_version_flag("--version", std::string("sparkle ") + kVersion);
    app.require_subcommand(1);

    BakeConfig config;
    std::map<std::string, std::vector<double>> triplets;
    std::string output = "out/sparkle_lut.exr";
    BakeOptions options;
    bool quiet = false;
    CLI::App* bake_cmd = app.add_subcommand("bake", "bake a sparkle LUT to an OpenEXR file");
    std::vector<std::string> config_paths;
    bake_cmd
        ->add_option("--config", config_paths,
                     "read parameters from a TOML file, keys spelled as the options "
                     "(`sparkle inspect --config LUT` prints one); may be given several "
                     "times (a paint, then a light): later files override earlier ones, and "
                     "options given on the command line override every file")
        ->take_all()
        ->allow_extra_args(false);
    add_bake_options(*bake_cmd, config, triplets);
    bake_cmd->add_option("-o,--output", output, "the LUT file to write (atomically)")
        ->capture_default_str()
        ->group("Output");
    std::string compression = "none";
    bake_cmd
        ->add_option("--compression", compression,
                     "the file's lossless OpenEXR codec: none (the default: the default LUT's write takes a third of "
                     "zip's time, the file is 26 % larger), rle, zip (16-scanline zlib: the smallest), zips "
                     "(one-scanline zlib)")
        ->check(CLI::IsMember({"zip", "zips", "rle", "none"}))
        ->capture_default_str()
        ->group("Output")
        ->configurable(false);
    bake_cmd
        ->add_option("--devices", options.devices,
                     "OpenCL devices: all, indices, cpu/gpu/accelerator or name substrings")
        ->capture_default_str()
        ->group("Devices")
        ->delimiter(',')
        ->configurable(false);
    bake_cmd
        ->add_option("--kernel-dir", options.kernel_dir,
                     "read kernel sources from this folder instead of the embedded ones "
                     "(default: $SPARKLE_KERNEL_DIR if set)")
        ->group("Devices")
        ->configurable(false)
        ->envname("SPARKLE_KERNEL_DIR");
    bake_cmd->add_flag("-q,--quiet", quiet, "no progress bar and no summary")->configurable(false);
    bool json = false;
    bake_cmd->add_flag("--json", json, "the summary as JSON on stdout (the progress bar stays on stderr unless -q)")
        ->configurable(false);

    std::string inspect_path;
    bool config_only = false;
    CLI::App* inspect_cmd = app.add_subcommand("inspect", "describe a LUT: axes, levels, channels, configuration");
    inspect_cmd->add_option("FILE", inspect_path, "a LUT written by `sparkle bake`")->required();
    inspect_cmd->add_flag("--config", config_only, "print only the TOML configuration it was baked with");
    inspect_cmd->add_flag("--json", json, "the description as JSON (without --method-map's maps)");
    int map_level = -1, map_phi = 0;
    CLI::Option* map_option = inspect_cmd->add_option(
        "--method-map", map_level, "print which sum law served each texel of this level (theta_d x theta_h)");
    CLI::Option* phi_option = inspect_cmd->add_option("--phi-d", map_phi,
                                                      "the phi_d slice of --method-map (default 0)");

    std::string export_path, export_folder, export_storage = "auto";
    double export_tolerance = -1;
    bool split_layers = false;
    CLI::App* export_cmd = app.add_subcommand("export",
                                              "write the textures an engine imports (docs/lut-format.md sec. 7, 13)");
    export_cmd->add_option("LUT", export_path, "a LUT written by `sparkle bake`")->required();
    export_cmd->add_option("-o,--output", export_folder, "the folder to write into (created if missing)")->required();
    export_cmd
        ->add_option("--storage", export_storage,
                     "auto: half floats per texture where the error they add stays within --tolerance, "
                     "else float; float; half (refused if a texture exceeds the tolerance)")
        ->check(CLI::IsMember({"auto", "float", "half"}))
        ->capture_default_str();
    export_cmd->add_option("--tolerance", export_tolerance,
                           "the largest half-float error allowed per channel (relative for N, mean, sparkle, "
                           "var; absolute for P0; of the 0.1-0.9 spread for the quantiles); default: the "
                           "LUT's own --tolerance");
    export_cmd->add_flag("--split-layers", split_layers,
                         "also one file per layer in layers/NAME_LLL.exr, for importers that build an array "
                         "from 2D textures (Unreal)");
    export_cmd->add_flag("-q,--quiet", quiet, "no summary");
    export_cmd->add_flag("--json", json, "the summary as JSON on stdout");

    std::string check_path;
    size_t check_samples = 30000;
    uint64_t check_seed = 1;
    CLI::App* check_cmd = app.add_subcommand(
        "check", "the LUT's lookup error at random directions against the model evaluated there exactly");
    check_cmd->add_option("LUT", check_path, "a LUT written by `sparkle bake`")->required();
    check_cmd->add_option("--samples", check_samples, "random (light, view, level) points")->capture_default_str();
    check_cmd->add_option("--seed", check_seed, "the points' seed")->capture_default_str();
    double check_light_max = -1, check_view_max = -1;
    check_cmd->add_option("--light-angle-max", check_light_max,
                          "largest light angle from the normal of the points, degrees (default: the LUT's "
                          "scene-light-angle-max)");
    check_cmd->add_option("--view-angle-max", check_view_max,
                          "largest view angle from the normal of the points, degrees (default: the LUT's "
                          "scene-view-angle-max)");
    double check_reference_tolerance = 0;
    check_cmd->add_option("--reference-tolerance", check_reference_tolerance,
                          "prepare the reference with this --tolerance (0.001 <= T < 1) instead of the LUT's, so "
                          "that the error also counts the LUT's law of the sum (default 0: the LUT's own)");
    check_cmd->add_flag("--json", json, "the percentiles as JSON");

    RenderRequest render_request;
    CLI::App* render_cmd = app.add_subcommand(
        "render", "render a painted object lit by the LUT's source to a linear EXR and a display PNG");
    render_cmd->add_option("LUT", render_request.lut, "a LUT written by `sparkle bake`")->required();
    render_cmd->add_option("-o,--output", render_request.output, "the linear EXR to write (atomically)")
        ->capture_default_str()
        ->group("Output");
    render_cmd
        ->add_option("--png", render_request.png,
                     "the display PNG to write (default: --output with the extension .png; none: no PNG)")
        ->group("Output");
    render_cmd
        ->add_option("--scene", render_request.scene_paths,
                     "read the scene from a TOML file, keys spelled as the options; may be given several times, "
                     "later files and the command line override")
        ->take_all()
        ->allow_extra_args(false);
    render_cmd
        ->add_option("--backend", render_request.backend,
                     "what shades the sparkle term: consumer (the reference consumer, double, on the CPU), glsl "
                     "(shaders/sparkle_lut.glsl in a headless OpenGL 4.5 context, from the LUT's engine export) or "
                     "flakes (the ground truth: the LUT's paint as explicit flakes fixed on the surface, no LUT "
                     "statistics; slow, docs/rendering.md)")
        ->capture_default_str()
        ->check(CLI::IsMember({"consumer", "glsl", "flakes"}));
    add_scene_options(*render_cmd, render_request);
    render_cmd->add_flag("-q,--quiet", render_request.quiet, "no progress bar and no summary");
    render_cmd->add_flag("--json", json, "the summary as JSON on stdout");

    CLI::App* devices_cmd = app.add_subcommand("devices", "list every OpenCL platform and device");
    devices_cmd->add_flag("--json", json, "the list as JSON");

    // Exit status (README, "Exit status"): 0 done; 2 not done, for any reason, with the reason on
    // stderr — CLI11's own parse errors included, whose own codes (104–114) are not passed on.
    if (argc == 1) {
        std::cerr << app.help()
                  << "\nsparkle: error: a subcommand is required: bake, inspect, export, check, render or devices\n";
        return 2;
    }
    try {
        app.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
        if (e.get_exit_code() == 0) return app.exit(e);  // --help, --version: printed, status 0
        std::string missing = missing_path_value(argc, argv);
        if (!missing.empty()) return fail("bake", missing);
        std::string sub = subcommand_of(argc, argv);
        if (sub.empty()) {  // CLI11 says only "A subcommand is required", whatever else is wrong
            std::string message = "a subcommand is required: bake, inspect, export, check, render or devices";
            for (int i = 1; i < argc; ++i)
                if (argv[i][0] == '-')
                    message += std::string("; ") + argv[i] + " is not an option of sparkle itself (--help, --version)";
            std::cerr << "sparkle: error: " << message << " (see sparkle --help)\n";
            return 2;
        }
        std::cerr << "sparkle " << sub << ": error: " << e.what() << " (see sparkle " << sub << " --help)\n";
        return 2;
    }
    if (const char* fault = std::getenv("SPARKLE_INJECT_FAULT")) {
        // Test hook "DEVICE:CHUNKS": that device fails after completing CHUNKS chunks.
        char* end = nullptr;
        long device = std::strtol(fault, &end, 10);
        if (end != fault) {
            options.fail_device = int(device);
            if (*end == ':') {
                const char* chunks = end + 1;
                long after = std::strtol(chunks, &end, 10);
                if (end != chunks) options.fail_after_chunks = int(after);
            }
        }
    }
    if (bake_cmd->parsed()) {
        for (const std::string& path : config_paths) {
            if (interrupted) break;  // run_bake reports it
            std::string error = merge_config_file(*bake_cmd, path, config, triplets);
            if (!error.empty()) return fail("bake", error);
        }
        return run_bake(config, triplets, output, options, quiet, json, compression_from_name(compression));
    }
    if (inspect_cmd->parsed()) {
        if (phi_option->count() > 0 && map_option->count() == 0)
            return fail("inspect", "--phi-d = " + std::to_string(map_phi) +
                                       " is given without --method-map: it chooses the phi_d slice of the method "
                                       "map (give --method-map LEVEL too)");
        return run_inspect(inspect_path, config_only, map_option->count() > 0, map_level, map_phi, json);
    }
    if (export_cmd->parsed())
        return run_export(export_path, export_folder, export_storage, export_tolerance, split_layers, quiet, json);
    if (check_cmd->parsed())
        return run_check(check_path, check_samples, check_seed, check_light_max, check_view_max,
                         check_reference_tolerance, json);
    if (render_cmd->parsed()) {
        for (const std::string& path : render_request.scene_paths) {
            std::string error = merge_scene_file(*render_cmd, path, render_request);
            if (!error.empty()) return fail("render", error);
        }
        return run_render(render_request, json);
    }
    if (devices_cmd->parsed()) return run_devices(json);
    return 0;
}

}  // namespace

int main(int argc, char** argv) {
    // An exception nothing else caught is still "not done" (status 2, README "Exit status"), with
    // its reason, rather than std::terminate's abort.
    try {
        return run_main(argc, argv);
    } catch (const std::exception& e) {
        std::cerr << "sparkle: error: " << e.what() << "\n";
    } catch (...) {
        std::cerr << "sparkle: error: unknown exception\n";
    }
    return 2;
}
