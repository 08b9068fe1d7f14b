// SPDX-License-Identifier: Apache-2.0
#include "test_support.hpp"

#include "sparkle/statistics.hpp"

#include <gtest/gtest.h>

#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <regex>
#include <sstream>
#include <stdexcept>

namespace sparkle::test {

namespace {
// Before main and before any OpenCL call: PoCL only, with the build tree's kernel cache and its
// cache of simulated visible fractions (shared by the test processes and the CLI they start).
const bool environment_ready = [] {
    setenv("OCL_ICD_VENDORS", "/etc/OpenCL/vendors/pocl.icd", 0);
    setenv("POCL_CACHE_DIR", SPARKLE_TEST_POCL_CACHE, 0);
    setenv("SPARKLE_CACHE_DIR", SPARKLE_TEST_SPARKLE_CACHE, 0);
    return true;
}();
}  // namespace

BakeConfig small_config() {
    BakeConfig c;
    c.theta_h_res = 16;
    c.theta_d_res = 8;
    c.phi_d_res = 4;
    c.levels = 4;
    return c;
}

std::string cli_path() {
    const char* p = std::getenv("SPARKLE_CLI");
    return p ? p : SPARKLE_TEST_CLI;
}

std::string source_dir() {
    const char* p = std::getenv("SPARKLE_SOURCE_DIR");
    return p ? p : SPARKLE_TEST_SOURCE_DIR;
}

static std::string slurp(const std::string& path) {
    std::ifstream in(path);
    std::ostringstream s;
    s << in.rdbuf();
    return s.str();
}

CommandResult run_command(const std::string& command_line) {
    std::string dir = make_temp_dir("cmd");
    std::string out = dir + "/out", err = dir + "/err";
    int status = std::system((command_line + " >" + out + " 2>" + err).c_str());
    CommandResult r;
    if (WIFEXITED(status)) r.exit_code = WEXITSTATUS(status);
    else if (WIFSIGNALED(status)) r.exit_code = 128 + WTERMSIG(status);
    r.out = slurp(out);
    r.err = slurp(err);
    std::filesystem::remove_all(dir);
    return r;
}

std::string read_bytes(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), {});
}

void write_bytes(const std::string& path, const std::string& bytes) {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out << bytes;
}

std::string make_temp_dir(const std::string& tag) {
    std::string pattern = (std::filesystem::temp_directory_path() / ("sparkle-" + tag + "-XXXXXX")).string();
    std::vector<char> buf(pattern.begin(), pattern.end());
    buf.push_back('\0');
    if (!mkdtemp(buf.data())) throw std::runtime_error("mkdtemp failed");
    return buf.data();
}

CounterRng::CounterRng(uint64_t seed) { key_ = {{uint32_t(seed), uint32_t(seed >> 32)}}; }

double CounterRng::uniform(uint64_t stream, uint32_t index, uint32_t k) const {
    r123::Philox4x32 philox;
    r123::Philox4x32::ctr_type ctr = {{uint32_t(stream), uint32_t(stream >> 32), index, k / 2}};
    auto out = philox(ctr, key_);
    uint64_t bits = (uint64_t(out[(k % 2) * 2]) << 21) ^ (uint64_t(out[(k % 2) * 2 + 1]) >> 11);
    return (double(bits & ((1ULL << 53) - 1)) + 0.5) / 9007199254740992.0;
}

double CounterRng::normal(uint64_t stream, uint32_t index, uint32_t k) const {
    double u1 = uniform(stream, index, k), u2 = uniform(stream, index, k + 1);
    return std::sqrt(-2 * std::log(u1)) * std::cos(2 * M_PI * u2);
}

int CounterRng::poisson(double mean, uint64_t stream, uint32_t index, uint32_t k) const {
    double u = uniform(stream, index, k);
    double p = std::exp(-mean), cdf = p;
    int n = 0;
    while (u > cdf && n < 100000) {
        ++n;
        p *= mean / n;
        cdf += p;
        if (p == 0 && n > mean) break;
    }
    return n;
}

RatioEstimate ratio_of_sums(const std::vector<double>& x, const std::vector<double>& y) {
    double sx = 0, sy = 0;
    for (size_t t = 0; t < x.size(); ++t) sx += x[t], sy += y[t];
    double q = sx / sy, var = 0;
    for (size_t t = 0; t < x.size(); ++t) var += (x[t] - q * y[t]) * (x[t] - q * y[t]);
    return {q, std::sqrt(var) / sy};
}

double ks_statistic(std::vector<double> a, std::vector<double> b) {
    return sparkle::ks_statistic(std::move(a), std::move(b));
}

double ks_critical_001(size_t n, size_t m) { return sparkle::ks_critical_001(n, m); }

}  // namespace sparkle::test

namespace sparkle::test {
std::string format_precise(double x) {
    char buf[64];
    std::snprintf(buf, sizeof buf, "%.9g", x);
    return buf;
}
}  // namespace sparkle::test

#include "sparkle/consumer.hpp"
#include "sparkle/model.hpp"

namespace sparkle::test {

ShapeLaw minimal_shape_law() {
    ShapeLaw law;
    law.rows = 2;
    law.columns = 1;
    law.log_n_min = float(std::log(1e-4));
    law.log_n_step = 1;
    law.values.assign(size_t(2) * kQuantileCount, 1.0f);
    return law;
}

LightTable minimal_light_table() {
    LightTable table;
    table.nodes = 2;
    table.values.assign(4, 1.0f);
    return table;
}

// The texels' physical N (the stored one times the air factors: docs/lut-format.md §5); texels beyond
// the critical cone, which stand for no real pair of directions, are never chosen.
Texel find_texel(const Lut& lut, int level, double target) {
    const BakeConfig& c = lut.config;
    const LutSampler sampler(lut);
    Texel best;
    double best_score = INFINITY;
    for (int k = 0; k < c.phi_d_res; ++k)
        for (int j = 0; j < c.theta_d_res; ++j)
            for (int i = 0; i < c.theta_h_res; ++i) {
                double l[3], v[3];
                double n = sampler.texel(level, k, j, i, l, v).count;
                if (n <= 0) continue;
                double score = std::fabs(std::log(n / target));
                if (score < best_score) best = {level, k, j, i, n}, best_score = score;
            }
    return best;
}

Texel find_texel_near(const Lut& lut, int level, const double l[3], const double v[3]) {
    const BakeConfig& c = lut.config;
    const LutSampler sampler(lut);
    Texel best;
    double best_score = -INFINITY;
    for (int k = 0; k < c.phi_d_res; ++k)
        for (int j = 0; j < c.theta_d_res; ++j)
            for (int i = 0; i < c.theta_h_res; ++i) {
                double lc[3], vc[3];
                Texel t{level, k, j, i, sampler.texel(level, k, j, i, lc, vc).count};
                if (!texel_directions(c, t, lc, vc)) continue;
                double score = l[0] * lc[0] + l[1] * lc[1] + l[2] * lc[2] + v[0] * vc[0] + v[1] * vc[1] + v[2] * vc[2];
                if (score > best_score) best = t, best_score = score;
            }
    return best;
}

bool texel_directions(const BakeConfig& c, const Texel& t, double l[3], double v[3]) {
    return texel_air_directions(c, t.i, t.j, t.k, l, v);
}

}  // namespace sparkle::test

#include <ImfChannelList.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfInputFile.h>
#include <ImfFloatAttribute.h>
#include <ImfIntAttribute.h>
#include <ImfOutputFile.h>
#include <ImfStringAttribute.h>

namespace sparkle::test {

std::string small_config_text() { return to_toml(small_config()); }

void write_crafted_lut(const std::string& path, const std::string& config_text, int width, int height, bool pixels) {
    // The header write_lut makes with ZIP (16-scanline blocks, the codec the crafted files' attacks
    // need), taken from a real file of the small grid.
    std::string dir = make_temp_dir("craft");
    Lut lut;
    lut.config = small_config();
    lut.software = "sparkle test";
    lut.devices = "none";
    lut.data.assign(lut.texel_count() * kChannelCount, 0.0f);
    lut.shape = minimal_shape_law();
    lut.light = minimal_light_table();
    write_lut(dir + "/base.exr", lut, nullptr, {}, LutCompression::Zip);
    Imf::Header header = Imf::InputFile((dir + "/base.exr").c_str()).header();
    std::filesystem::remove_all(dir);

    Imath::Box2i window({0, 0}, {width - 1, height - 1});
    header.dataWindow() = window;
    header.displayWindow() = window;
    header.insert("sparkleConfig", Imf::StringAttribute(config_text));
    try {
        BakeConfig c = config_from_toml(config_text);
        header.insert("sparkleThetaHRes", Imf::IntAttribute(c.theta_h_res));
        header.insert("sparkleThetaDRes", Imf::IntAttribute(c.theta_d_res));
        header.insert("sparklePhiDRes", Imf::IntAttribute(c.phi_d_res));
        header.insert("sparkleLevels", Imf::IntAttribute(c.levels));
        header.insert("sparkleBaseTexel", Imf::FloatAttribute(float(c.base_texel)));
    } catch (const std::exception&) {
    }
    Imf::OutputFile out(path.c_str(), header);
    if (!pixels) return;  // the destructor writes the (zero) offset table
    std::vector<float> zeros(size_t(width) * height, 0.0f);
    Imf::FrameBuffer frame;
    for (const std::string& name : channel_names())
        frame.insert(name, Imf::Slice(Imf::FLOAT, (char*)zeros.data(), sizeof(float), sizeof(float) * width));
    out.setFrameBuffer(frame);
    out.writePixels(height);
}

int64_t parse_shader_int(std::string text) {
    text = std::regex_replace(text, std::regex("^\\s+|\\s+$"), "");
    const size_t minus = text.find(" - ");
    if (minus != std::string::npos)
        return parse_shader_int(text.substr(0, minus)) - parse_shader_int(text.substr(minus + 3));
    if (!text.empty() && (text.back() == 'u' || text.back() == 'U')) text.pop_back();
    return std::stoll(text, nullptr, 0);
}

int check_keyed_known_answers(const std::string& shader_source, const std::string& language) {
    const std::regex row(
        "SPK_TEST_KEYED\\((\\d+)u, ([^,]+), ([^,]+), ([^,]+), ([^,]+), ([^,]+), ([^,]+), ([^,]+), (\\d+)u, (\\d+)u\\)");
    const std::string doc = read_bytes(source_dir() + "/docs/lut-format.md");
    int rows = 0;
    for (auto it = std::sregex_iterator(shader_source.begin(), shader_source.end(), row); it != std::sregex_iterator();
         ++it) {
        const std::smatch& m = *it;
        const int bit = std::stoi(m[1]);
        EXPECT_GE(bit, 16);
        EXPECT_LT(bit, 24);
        const uint32_t h = cell_hash(int32_t(parse_shader_int(m[2])), int32_t(parse_shader_int(m[3])),
                                     uint32_t(parse_shader_int(m[4])), uint32_t(parse_shader_int(m[5])));
        const int32_t d[3] = {int32_t(parse_shader_int(m[6])), int32_t(parse_shader_int(m[7])),
                              int32_t(parse_shader_int(m[8]))};
        const uint32_t g = direction_keyed_hash(h, d), fine = hash32(g ^ kFineHashOffset);
        const DrawUniform u = draw_uniform(g);
        EXPECT_EQ(u.coarse, double(g >> 8));
        EXPECT_EQ(u.fine, ((fine >> 8) + 0.5) / 16777216.0);
        EXPECT_EQ(std::stoll(m[9]), int64_t(g >> 8)) << language << " keyed row " << bit;
        EXPECT_EQ(std::stoll(m[10]), int64_t(fine >> 8)) << language << " keyed row " << bit;
        // The document's row of this g (§9's second table): every column.
        char hex[16];
        std::snprintf(hex, sizeof hex, "0x%08x", g);
        const size_t at = doc.find("| " + std::string(hex) + " |");
        EXPECT_NE(at, std::string::npos) << hex << " missing in docs/lut-format.md §9";
        if (at != std::string::npos) {
            const size_t begin = doc.rfind('\n', at) + 1, end = doc.find('\n', at);
            std::string line = doc.substr(begin, end - begin);
            const std::string minus = "\u2212";  // the document's minus sign
            for (size_t p; (p = line.find(minus)) != std::string::npos;) line.replace(p, minus.size(), "-");
            std::vector<std::string> cells;
            std::stringstream cut(line);
            for (std::string cell; std::getline(cut, cell, '|');) {
                cell = std::regex_replace(cell, std::regex("^\\s+|\\s+$"), "");
                if (!cell.empty()) cells.push_back(cell);
            }
            EXPECT_EQ(cells.size(), 10u) << line;
            if (cells.size() == 10) {
                EXPECT_EQ(std::stoll(cells[0]), parse_shader_int(m[2])) << line;
                EXPECT_EQ(std::stoll(cells[1]), parse_shader_int(m[3])) << line;
                EXPECT_EQ(std::stoll(cells[2]), parse_shader_int(m[4])) << line;
                EXPECT_EQ(std::stoll(cells[3], nullptr, 16), parse_shader_int(m[5])) << line;
                char d_text[64];
                std::snprintf(d_text, sizeof d_text, "(%d, %d, %d)", d[0], d[1], d[2]);
                EXPECT_EQ(cells[4], d_text) << line;
                EXPECT_EQ(std::stoll(cells[6]), int64_t(g >> 8)) << line;
                EXPECT_EQ(uint32_t(std::stoull(cells[7], nullptr, 16)), fine) << line;
                EXPECT_EQ(std::stoll(cells[8]), int64_t(fine >> 8)) << line;
                EXPECT_NEAR(std::stod(cells[9]), arrival(u), 1e-15 * arrival(u)) << line;
            }
        }
        ++rows;
    }
    return rows;
}

}  // namespace sparkle::test
