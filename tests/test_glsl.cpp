// SPDX-License-Identifier: Apache-2.0
// shaders/sparkle_lut.glsl against the reference consumer (host/format/src/consumer.cpp): it compiles as a
// GLSL 4.50 fragment shader (glslangValidator, package glslang-tools), its hash constants and
// quantile levels are the C++ ones, and its hash chain gives the known answers of
// docs/lut-format.md §9. The shader cannot run here; its known-answer check is folded to a constant
// by spirv-opt (package spirv-tools, a dependency of glslang-tools) and that constant is read back.
#include <gtest/gtest.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "sparkle/consumer.hpp"
#include "sparkle/shape_table.hpp"
#include "test_support.hpp"

using namespace sparkle;

namespace {

struct KnownAnswer {
    int32_t x, y;
    uint32_t level, seed;
    uint32_t hash;  // the final h of the chain; the uniform is ((h >> 8) + 0.5) / 2^24
};

// docs/lut-format.md §9, computed with sparkle::cell_uniform.
const KnownAnswer kKnownAnswers[8] = {
    {0, 0, 0, 0x00000000u, 0xe02924b7u},
    {1, 0, 0, 0x00000000u, 0xf2fa6842u},
    {0, 1, 0, 0x00000000u, 0xbcda15adu},
    {-1, -1, 0, 0x00000000u, 0xe0130afeu},
    {12345, -6789, 3, 0x00000007u, 0xaae2f1f1u},
    {INT32_MIN, INT32_MAX, 9, 0xffffffffu, 0x4b663819u},
    {42, 17, 1, 0x00000007u ^ 0x9e3779b9u, 0x5d7de7e3u},
    {1000, 2000, 5, 0x075bcd15u, 0x541d2ab7u},
};

std::string shader_path() { return test::source_dir() + "/shaders/sparkle_lut.glsl"; }

std::string slurp(const std::string& path) {
    std::ifstream in(path);
    EXPECT_TRUE(in.good()) << "cannot read " << path;
    std::ostringstream s;
    s << in.rdbuf();
    return s.str();
}

std::string shell_quote(const std::string& s) { return "'" + s + "'"; }

bool have_tool(const std::string& name) { return test::run_command("command -v " + name).exit_code == 0; }

// glslang 12 accepts -D only together with -l; --glsl-version stands in for the #version line
// the include leaves to the including shader.
std::string glslang(const std::string& extra) {
    return "glslangValidator -l -S frag --glsl-version 450 -DSPARKLE_LUT_GLSL_TEST " + extra + " " +
           shell_quote(shader_path());
}

}  // namespace

TEST(Glsl, CompilesAsFragmentShader) {
    ASSERT_TRUE(have_tool("glslangValidator"))
        << "glslangValidator not found: install glslang-tools (scripts/install-deps.sh)";
    for (const char* extra :
         {"", "-DSPK_LUT_EXACT_FILTER", "-DSPK_LUT_FLIP_V", "-DSPK_LUT_EXACT_FILTER -DSPK_LUT_FLIP_V"}) {
        test::CommandResult r = test::run_command(glslang(extra));
        EXPECT_EQ(r.exit_code, 0) << "glslangValidator " << extra << ":\n" << r.out << r.err;
    }
}

TEST(Glsl, CompilesToSpirvForOpenGlAndVulkan) {
    ASSERT_TRUE(have_tool("glslangValidator"));
    std::string dir = test::make_temp_dir("glsl");
    for (const char* target : {"-G", "-V"}) {
        test::CommandResult r = test::run_command(
            glslang(std::string(target) + " -o " + shell_quote(dir + "/out.spv")));
        EXPECT_EQ(r.exit_code, 0) << "glslangValidator " << target << ":\n" << r.out << r.err;
    }
    std::filesystem::remove_all(dir);
}

// Plain ASCII: GLSL 4.50 allows UTF-8 only in comments, and older drivers reject even that.
TEST(Glsl, IsAscii) {
    std::string glsl = slurp(shader_path());
    for (size_t i = 0; i < glsl.size(); ++i)
        ASSERT_LT((unsigned char)glsl[i], 128u) << "non-ASCII byte at offset " << i;
}

TEST(Glsl, HashConstantsMatchTheConsumer) {
    std::string glsl = slurp(shader_path());
    std::string cpp = slurp(test::source_dir() + "/host/format/src/consumer.cpp");
    for (const char* constant : {"0x7feb352d", "0x846ca68b"}) {
        EXPECT_NE(glsl.find(constant), std::string::npos) << constant << " missing in the GLSL";
        EXPECT_NE(cpp.find(constant), std::string::npos) << constant << " missing in consumer.cpp";
    }
    // The fine part's and the direction lattice's offsets of consumer.hpp, where the chain uses them.
    for (const char* use : {"spk_hash32(h ^ 0x3c6ef372u)", "spk_hash32(cellHash ^ 0xa54ff53au)",
                            "spk_hash32(cellHash ^ 0x510e527fu)", "spk_hash32(cellHash ^ 0x9b05688cu)"})
        EXPECT_NE(glsl.find(use), std::string::npos) << use << " missing in the GLSL";
    EXPECT_EQ(kFineHashOffset, 0x3c6ef372u);
    // The direction lattice's side per source radius, 3π/8 in float, as the consumer's.
    EXPECT_NE(glsl.find("1.1780972 * info.sourceRadius"), std::string::npos) << "the lattice side in the GLSL";
    EXPECT_EQ(kDirectionSidePerRadius, float(3 * M_PI / 8));
    EXPECT_EQ(kDirectionSidePerRadius, 1.1780972f);
    EXPECT_EQ(kDirectionHashOffsets[0], 0xa54ff53au);
    EXPECT_EQ(kDirectionHashOffsets[1], 0x510e527fu);
    EXPECT_EQ(kDirectionHashOffsets[2], 0x9b05688cu);
    // The shifts of lowbias32, in order, in the GLSL hash.
    std::regex body("uint spk_hash32\\(uint x\\) \\{([^}]*)\\}");
    std::smatch m;
    ASSERT_TRUE(std::regex_search(glsl, m, body)) << "spk_hash32 not found";
    std::regex step("x \\^= x >> (\\d+)u;|x \\*= (0x[0-9a-f]+)u;");
    std::vector<std::string> steps;
    std::string text = m[1];
    for (auto it = std::sregex_iterator(text.begin(), text.end(), step); it != std::sregex_iterator(); ++it)
        steps.push_back((*it)[1].matched ? (*it)[1].str() : (*it)[2].str());
    EXPECT_EQ(steps, (std::vector<std::string>{"16", "0x7feb352d", "15", "0x846ca68b", "16"}));
    EXPECT_EQ(hash32(0u), 0u);
    EXPECT_EQ(hash32(1u), 0x688990c0u);
}

TEST(Glsl, QuantileLevelsMatchTheConsumer) {
    std::string glsl = slurp(shader_path());
    std::smatch m;
    ASSERT_TRUE(std::regex_search(glsl, m,
                                  std::regex("SPK_QUANTILE_LEVELS\\[SPK_QUANTILES\\] = "
                                             "float\\[SPK_QUANTILES\\]\\(([^)]*)\\)")));
    std::stringstream list(m[1].str());
    std::vector<float> levels;
    for (std::string item; std::getline(list, item, ',');) levels.push_back(std::stof(item));
    ASSERT_EQ(levels.size(), size_t(kQuantileCount));
    for (int i = 0; i < kQuantileCount; ++i) EXPECT_EQ(levels[i], float(quantile_levels()[i])) << "level " << i;
}

TEST(Glsl, KnownAnswersOfTheConsumer) {
    for (const KnownAnswer& k : kKnownAnswers) {
        uint32_t h = hash32(k.seed ^ kCellHashOffset);
        h = hash32(h ^ k.level);
        h = hash32(h ^ uint32_t(k.x));
        h = hash32(h ^ uint32_t(k.y));
        EXPECT_EQ(h, k.hash) << k.x << ", " << k.y;
        EXPECT_EQ(cell_uniform(k.x, k.y, k.level, k.seed), ((k.hash >> 8) + 0.5) / 16777216.0);
    }
    // The same table in the GLSL harness and in the documentation.
    std::string glsl = slurp(shader_path());
    std::regex row("SPK_TEST_KNOWN\\((\\d+)u, ([^,]+), ([^,]+), ([^,]+), ([^,]+), (\\d+)u\\)");
    int rows = 0;
    for (auto it = std::sregex_iterator(glsl.begin(), glsl.end(), row); it != std::sregex_iterator(); ++it) {
        const std::smatch& m = *it;
        int bit = std::stoi(m[1]);
        ASSERT_LT(bit, 8);
        const KnownAnswer& k = kKnownAnswers[bit];
        EXPECT_EQ(test::parse_shader_int(m[2]), int64_t(k.x)) << "GLSL row " << bit;
        EXPECT_EQ(test::parse_shader_int(m[3]), int64_t(k.y)) << "GLSL row " << bit;
        EXPECT_EQ(test::parse_shader_int(m[4]), int64_t(k.level)) << "GLSL row " << bit;
        EXPECT_EQ(test::parse_shader_int(m[5]), int64_t(k.seed)) << "GLSL row " << bit;
        EXPECT_EQ(test::parse_shader_int(m[6]), int64_t(k.hash >> 8)) << "GLSL row " << bit;
        ++rows;
    }
    EXPECT_EQ(rows, 8) << "the GLSL harness should hold the 8 known answers";
    std::string doc = slurp(test::source_dir() + "/docs/lut-format.md");
    for (const KnownAnswer& k : kKnownAnswers) {
        char hex[16];
        std::snprintf(hex, sizeof hex, "0x%08x", k.hash);
        EXPECT_NE(doc.find(hex), std::string::npos) << hex << " missing in docs/lut-format.md §9";
    }
}

// The harness writes a bit mask of the known answers its hash chain gets wrong; all its inputs are
// constants, so spirv-opt -O inlines and folds it: the stored value must be the constant 0.
TEST(Glsl, ShaderHashGivesTheKnownAnswers) {
    ASSERT_TRUE(have_tool("glslangValidator"));
    if (!have_tool("spirv-opt") || !have_tool("spirv-dis")) GTEST_SKIP() << "spirv-tools not installed";
    std::string dir = test::make_temp_dir("glsl");
    std::string spv = dir + "/harness.spv", opt = dir + "/harness.opt.spv";
    test::CommandResult r = test::run_command(glslang("-G -o " + shell_quote(spv)));
    ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
    r = test::run_command("spirv-opt -O " + shell_quote(spv) + " -o " + shell_quote(opt));
    ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
    r = test::run_command("spirv-dis " + shell_quote(opt));
    ASSERT_EQ(r.exit_code, 0) << r.err;
    std::filesystem::remove_all(dir);
    std::smatch store;
    ASSERT_TRUE(std::regex_search(r.out, store, std::regex("OpStore %spk_test_hash_mismatch (%\\w+)")))
        << "no store to spk_test_hash_mismatch in the optimised shader";
    std::smatch constant;
    std::string id = store[1];
    if (!std::regex_search(r.out, constant, std::regex(id + " = OpConstant %uint (\\d+)")))
        GTEST_SKIP() << "spirv-opt did not fold the known-answer check to a constant";
    uint32_t mask = uint32_t(std::stoul(constant[1]));
    EXPECT_EQ(mask & 0xff00u, 0u) << "the draw uniform's fine part differs from draw_uniform (rows 8..15)";
    EXPECT_EQ(mask & 0xff0000u, 0u) << "the direction-keyed hash differs from direction_keyed_hash (rows 16..23)";
    for (int bit = 0; bit < 8; ++bit)
        EXPECT_FALSE(mask & (1u << bit)) << "GLSL hash chain differs from cell_hash at " << kKnownAnswers[bit].x << ", "
                                         << kKnownAnswers[bit].y << ", level " << kKnownAnswers[bit].level << ", seed "
                                         << kKnownAnswers[bit].seed;
}

// The draw uniform's fine part (docs/lut-format.md §8 step 4, §9): the harness's SPK_TEST_FINE rows
// are the consumer's draw_uniform at the 8 known inputs, bits 8..15 of the folded mask.
TEST(Glsl, FineKnownAnswersOfTheConsumer) {
    std::string source = slurp(shader_path());
    std::regex row("SPK_TEST_FINE\\((\\d+)u, ([^,]+), ([^,]+), ([^,]+), ([^,]+), (\\d+)u\\)");
    int rows = 0;
    std::string doc = slurp(test::source_dir() + "/docs/lut-format.md");
    for (auto it = std::sregex_iterator(source.begin(), source.end(), row); it != std::sregex_iterator(); ++it) {
        const std::smatch& m = *it;
        int bit = std::stoi(m[1]);
        ASSERT_GE(bit, 8);
        ASSERT_LT(bit, 16);
        const KnownAnswer& k = kKnownAnswers[bit - 8];
        uint32_t fine = hash32(k.hash ^ kFineHashOffset);
        DrawUniform u = draw_uniform(k.x, k.y, k.level, k.seed);
        EXPECT_EQ(u.coarse, double(k.hash >> 8));
        EXPECT_EQ(u.fine, ((fine >> 8) + 0.5) / 16777216.0);
        EXPECT_EQ(std::stoll(m[6]), int64_t(fine >> 8)) << "GLSL fine row " << bit;
        char hex[16];
        std::snprintf(hex, sizeof hex, "0x%08x", fine);
        EXPECT_NE(doc.find(hex), std::string::npos) << hex << " missing in docs/lut-format.md §9";
        ++rows;
    }
    EXPECT_EQ(rows, 8);
}

// The direction key (docs/lut-format.md §8 step 4, §9's second table): the harness's SPK_TEST_KEYED
// rows are the consumer's direction_keyed_hash and draw_uniform, bits 16..23 of the folded mask.
TEST(Glsl, KeyedKnownAnswersOfTheConsumer) {
    EXPECT_EQ(test::check_keyed_known_answers(slurp(shader_path()), "GLSL"), 8);
}
