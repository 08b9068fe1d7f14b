// SPDX-License-Identifier: Apache-2.0
// shaders/sparkle_lut.hlsl against the reference consumer (host/format/src/consumer.cpp) and the
// GLSL include (shaders/sparkle_lut.glsl): it compiles as a pixel shader with glslang's HLSL front
// end (glslangValidator -D, package glslang-tools; DirectXShaderCompiler is not packaged in
// Debian 12), to SPIR-V that spirv-val accepts; its hash constants and quantile levels are the C++
// and GLSL ones, and its hash chain gives the known answers of docs/lut-format.md §9. The shader
// cannot run here; its known-answer check is folded to a constant by spirv-opt (package
// spirv-tools, a dependency of glslang-tools) and that constant is read back, as in test_glsl.cpp.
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

// docs/lut-format.md §9, computed with sparkle::cell_uniform (the table of test_glsl.cpp).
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

std::string shader_path() { return test::source_dir() + "/shaders/sparkle_lut.hlsl"; }
std::string glsl_path() { return test::source_dir() + "/shaders/sparkle_lut.glsl"; }

std::string slurp(const std::string& path) {
    std::ifstream in(path);
    EXPECT_TRUE(in.good()) << "cannot read " << path;
    std::ostringstream s;
    s << in.rdbuf();
    return s.str();
}

std::string shell_quote(const std::string& s) { return "'" + s + "'"; }

bool have_tool(const std::string& name) { return test::run_command("command -v " + name).exit_code == 0; }

// glslang's HLSL front end (-D) compiles HLSL only to SPIR-V: every call has -V (Vulkan
// semantics) and an output file. -e names the harness's entry point, -S the stage.
std::string glslang(const std::string& extra) {
    return "glslangValidator -D -e spk_test_main -S frag -DSPARKLE_LUT_HLSL_TEST " + extra + " " +
           shell_quote(shader_path());
}

// The shift / multiply sequence of spk_hash32 in a shader source.
std::vector<std::string> hash_steps(const std::string& source) {
    std::regex body("uint spk_hash32\\(uint x\\) \\{([^}]*)\\}");
    std::smatch m;
    if (!std::regex_search(source, m, body)) return {};
    std::regex step("x \\^= x >> (\\d+)u;|x \\*= (0x[0-9a-f]+)u;");
    std::vector<std::string> steps;
    std::string text = m[1];
    for (auto it = std::sregex_iterator(text.begin(), text.end(), step); it != std::sregex_iterator(); ++it)
        steps.push_back((*it)[1].matched ? (*it)[1].str() : (*it)[2].str());
    return steps;
}

// The SPK_TEST_KNOWN rows of a harness, as (bit, x, y, level, seed, h >> 8).
std::vector<std::vector<int64_t>> known_rows(const std::string& source) {
    std::regex row("SPK_TEST_KNOWN\\((\\d+)u, ([^,]+), ([^,]+), ([^,]+), ([^,]+), (\\d+)u\\)");
    std::vector<std::vector<int64_t>> rows;
    for (auto it = std::sregex_iterator(source.begin(), source.end(), row); it != std::sregex_iterator(); ++it) {
        std::vector<int64_t> r;
        for (int i = 1; i <= 6; ++i) r.push_back(test::parse_shader_int((*it)[i]));
        rows.push_back(r);
    }
    return rows;
}

}  // namespace

// Both filter variants compile and give SPIR-V that spirv-val accepts (glslang 12 can emit
// invalid SPIR-V from valid HLSL, e.g. for ldexp, so a zero exit status alone is not enough).
TEST(Hlsl, CompilesAsPixelShader) {
    ASSERT_TRUE(have_tool("glslangValidator"))
        << "glslangValidator not found: install glslang-tools (scripts/install-deps.sh)";
    bool validate = have_tool("spirv-val");
    std::string dir = test::make_temp_dir("hlsl");
    std::string spv = dir + "/out.spv";
    for (const char* extra :
         {"", "-DSPK_LUT_EXACT_FILTER", "-DSPK_LUT_FLIP_V", "-DSPK_LUT_EXACT_FILTER -DSPK_LUT_FLIP_V"}) {
        std::filesystem::remove(spv);
        test::CommandResult r = test::run_command(glslang(std::string(extra) + " -V -o " + shell_quote(spv)));
        EXPECT_EQ(r.exit_code, 0) << "glslangValidator " << extra << ":\n" << r.out << r.err;
        if (r.exit_code != 0 || !validate) continue;
        r = test::run_command("spirv-val " + shell_quote(spv));
        EXPECT_EQ(r.exit_code, 0) << "spirv-val " << extra << ":\n" << r.out << r.err;
    }
    std::filesystem::remove_all(dir);
}

// SPK_LUT_REGISTER / SPK_LUT_SAMPLER_REGISTER move the registers, which glslang maps to Vulkan
// bindings (register tN, spaceM -> Binding N, DescriptorSet M).
TEST(Hlsl, RegisterMacrosMoveTheBindings) {
    ASSERT_TRUE(have_tool("glslangValidator"));
    if (!have_tool("spirv-dis")) GTEST_SKIP() << "spirv-tools not installed";
    std::string dir = test::make_temp_dir("hlsl");
    std::string spv = dir + "/out.spv";
    struct Case {
        std::string defines;
        int lut_set, lut_binding, sampler_set, sampler_binding;
    };
    for (const Case& c :
         {Case{"", 0, 0, 0, 0}, Case{"'-DSPK_LUT_REGISTER=t4, space1' -DSPK_LUT_SAMPLER_REGISTER=s2", 1, 4, 0, 2}}) {
        test::CommandResult r = test::run_command(glslang(c.defines + " -V -o " + shell_quote(spv)));
        ASSERT_EQ(r.exit_code, 0) << c.defines << ":\n" << r.out << r.err;
        r = test::run_command("spirv-dis " + shell_quote(spv));
        ASSERT_EQ(r.exit_code, 0) << r.err;
        for (const std::string& line : {"OpDecorate %spk_lut DescriptorSet " + std::to_string(c.lut_set),
                                        "OpDecorate %spk_lut Binding " + std::to_string(c.lut_binding),
                                        "OpDecorate %spk_lut_sampler DescriptorSet " + std::to_string(c.sampler_set),
                                        "OpDecorate %spk_lut_sampler Binding " + std::to_string(c.sampler_binding)})
            EXPECT_TRUE(std::regex_search(r.out, std::regex(line + "\\n"))) << c.defines << ": no " << line;
    }
    std::filesystem::remove_all(dir);
}

// Plain ASCII, as the GLSL include: no compiler or editor encoding surprises.
TEST(Hlsl, IsAscii) {
    std::string hlsl = slurp(shader_path());
    ASSERT_FALSE(hlsl.empty());
    for (size_t i = 0; i < hlsl.size(); ++i)
        ASSERT_LT((unsigned char)hlsl[i], 128u) << "non-ASCII byte at offset " << i;
}

TEST(Hlsl, HashConstantsMatchTheConsumerAndTheGlsl) {
    std::string hlsl = slurp(shader_path());
    std::string glsl = slurp(glsl_path());
    std::string cpp = slurp(test::source_dir() + "/host/format/src/consumer.cpp");
    std::string hpp = slurp(test::source_dir() + "/host/format/include/sparkle/consumer.hpp");
    for (const char* constant : {"0x7feb352d", "0x846ca68b"}) {
        EXPECT_NE(hlsl.find(constant), std::string::npos) << constant << " missing in the HLSL";
        EXPECT_NE(glsl.find(constant), std::string::npos) << constant << " missing in the GLSL";
        EXPECT_NE(cpp.find(constant), std::string::npos) << constant << " missing in consumer.cpp";
    }
    // The seed offset kCellHashOffset, the fine part's and the direction lattice's offsets, where
    // the chain uses them.
    EXPECT_EQ(kCellHashOffset, 0x6a09e667u);
    EXPECT_EQ(kFineHashOffset, 0x3c6ef372u);
    // The direction lattice's side per source radius, 3π/8 in float, as the consumer's.
    EXPECT_NE(hlsl.find("1.1780972 * info.sourceRadius"), std::string::npos) << "the lattice side in the HLSL";
    EXPECT_EQ(kDirectionSidePerRadius, float(3 * M_PI / 8));
    EXPECT_EQ(kDirectionHashOffsets[0], 0xa54ff53au);
    EXPECT_EQ(kDirectionHashOffsets[1], 0x510e527fu);
    EXPECT_EQ(kDirectionHashOffsets[2], 0x9b05688cu);
    for (const char* constant : {"0x6a09e667", "0x3c6ef372", "0xa54ff53a", "0x510e527f", "0x9b05688c"})
        EXPECT_NE(hpp.find(constant), std::string::npos) << constant << " moved out of consumer.hpp";
    for (const char* use :
         {"spk_hash32(seed ^ 0x6a09e667u)", "spk_hash32(h ^ 0x3c6ef372u)", "spk_hash32(cellHash ^ 0xa54ff53au)",
          "spk_hash32(cellHash ^ 0x510e527fu)", "spk_hash32(cellHash ^ 0x9b05688cu)"}) {
        EXPECT_NE(hlsl.find(use), std::string::npos) << use << " missing in the HLSL";
        EXPECT_NE(glsl.find(use), std::string::npos) << use << " missing in the GLSL";
    }
    // The shifts and multipliers of lowbias32, in order, in both hashes.
    std::vector<std::string> expected{"16", "0x7feb352d", "15", "0x846ca68b", "16"};
    EXPECT_EQ(hash_steps(hlsl), expected) << "spk_hash32 in the HLSL";
    EXPECT_EQ(hash_steps(glsl), expected) << "spk_hash32 in the GLSL";
    EXPECT_EQ(hash32(0u), 0u);
    EXPECT_EQ(hash32(1u), 0x688990c0u);
}

TEST(Hlsl, QuantileLevelsMatchTheConsumer) {
    std::string hlsl = slurp(shader_path());
    std::smatch m;
    ASSERT_TRUE(std::regex_search(hlsl, m,
                                  std::regex("static const float SPK_QUANTILE_LEVELS"
                                             "\\[SPK_QUANTILES\\] = \\{([^}]*)\\}")));
    std::stringstream list(m[1].str());
    std::vector<float> levels;
    for (std::string item; std::getline(list, item, ',');) levels.push_back(std::stof(item));
    ASSERT_EQ(levels.size(), size_t(kQuantileCount));
    for (int i = 0; i < kQuantileCount; ++i) EXPECT_EQ(levels[i], float(quantile_levels()[i])) << "level " << i;
    EXPECT_NE(hlsl.find("#define SPK_QUANTILES " + std::to_string(kQuantileCount) + "\n"), std::string::npos);
    // The same text as the GLSL's list.
    std::string glsl = slurp(glsl_path());
    std::smatch g;
    ASSERT_TRUE(std::regex_search(glsl, g,
                                  std::regex("SPK_QUANTILE_LEVELS\\[SPK_QUANTILES\\] = "
                                             "float\\[SPK_QUANTILES\\]\\(([^)]*)\\)")));
    EXPECT_EQ(m[1].str(), g[1].str());
}

// The HLSL harness holds the 8 known answers of the consumer, and the GLSL harness the same rows.
TEST(Hlsl, KnownAnswersOfTheConsumer) {
    std::vector<std::vector<int64_t>> rows = known_rows(slurp(shader_path()));
    ASSERT_EQ(rows.size(), 8u) << "the HLSL harness should hold the 8 known answers";
    for (const std::vector<int64_t>& row : rows) {
        ASSERT_LT(row[0], 8);
        const KnownAnswer& k = kKnownAnswers[row[0]];
        EXPECT_EQ(cell_uniform(k.x, k.y, k.level, k.seed), ((k.hash >> 8) + 0.5) / 16777216.0);
        EXPECT_EQ(row[1], int64_t(k.x)) << "HLSL row " << row[0];
        EXPECT_EQ(row[2], int64_t(k.y)) << "HLSL row " << row[0];
        EXPECT_EQ(row[3], int64_t(k.level)) << "HLSL row " << row[0];
        EXPECT_EQ(row[4], int64_t(k.seed)) << "HLSL row " << row[0];
        EXPECT_EQ(row[5], int64_t(k.hash >> 8)) << "HLSL row " << row[0];
    }
    EXPECT_EQ(rows, known_rows(slurp(glsl_path()))) << "the HLSL and GLSL harnesses differ";
}

// The harness writes a bit mask of the known answers its hash chain gets wrong; all its inputs are
// constants, so spirv-opt -O inlines and folds it: the stored value must be the constant 0. Unlike
// test_glsl.cpp, an unfolded store fails (it folds with the tools of Debian 12).
TEST(Hlsl, ShaderHashGivesTheKnownAnswers) {
    ASSERT_TRUE(have_tool("glslangValidator"));
    if (!have_tool("spirv-opt") || !have_tool("spirv-dis")) GTEST_SKIP() << "spirv-tools not installed";
    std::string dir = test::make_temp_dir("hlsl");
    std::string spv = dir + "/harness.spv", opt = dir + "/harness.opt.spv";
    test::CommandResult r = test::run_command(glslang("-V -o " + shell_quote(spv)));
    ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
    r = test::run_command("spirv-opt -O " + shell_quote(spv) + " -o " + shell_quote(opt));
    ASSERT_EQ(r.exit_code, 0) << r.out << r.err;
    r = test::run_command("spirv-dis " + shell_quote(opt));
    ASSERT_EQ(r.exit_code, 0) << r.err;
    std::filesystem::remove_all(dir);
    // The out parameter is the Output variable %spk_test_hash_mismatch, stored once.
    std::regex store_re("OpStore %spk_test_hash_mismatch (%\\w+)");
    auto stores = std::distance(std::sregex_iterator(r.out.begin(), r.out.end(), store_re), std::sregex_iterator());
    std::smatch store;
    ASSERT_TRUE(std::regex_search(r.out, store, store_re))
        << "no store to spk_test_hash_mismatch in the optimised shader";
    EXPECT_EQ(stores, 1);
    std::smatch constant;
    std::string id = store[1];
    ASSERT_TRUE(std::regex_search(r.out, constant, std::regex(id + " = OpConstant %uint (\\d+)\\n")))
        << "spirv-opt did not fold the known-answer check to a constant (" << id << ")";
    uint32_t mask = uint32_t(std::stoul(constant[1]));
    EXPECT_EQ(mask, 0u);
    for (int bit = 0; bit < 8; ++bit)
        EXPECT_FALSE(mask & (1u << bit)) << "HLSL hash chain differs from cell_hash at " << kKnownAnswers[bit].x << ", "
                                         << kKnownAnswers[bit].y << ", level " << kKnownAnswers[bit].level << ", seed "
                                         << kKnownAnswers[bit].seed;
}

// The draw uniform's fine part (docs/lut-format.md §8 step 4, §9): the harness's SPK_TEST_FINE rows
// are the consumer's draw_uniform at the 8 known inputs, bits 8..15 of the folded mask.
TEST(Hlsl, FineKnownAnswersOfTheConsumer) {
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
        EXPECT_EQ(std::stoll(m[6]), int64_t(fine >> 8)) << "HLSL fine row " << bit;
        char hex[16];
        std::snprintf(hex, sizeof hex, "0x%08x", fine);
        EXPECT_NE(doc.find(hex), std::string::npos) << hex << " missing in docs/lut-format.md §9";
        ++rows;
    }
    EXPECT_EQ(rows, 8);
}

// The direction key (docs/lut-format.md §8 step 4, §9's second table): the harness's SPK_TEST_KEYED
// rows are the consumer's direction_keyed_hash and draw_uniform, bits 16..23 of the folded mask.
TEST(Hlsl, KeyedKnownAnswersOfTheConsumer) {
    EXPECT_EQ(test::check_keyed_known_answers(slurp(shader_path()), "HLSL"), 8);
}
