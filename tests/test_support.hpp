// SPDX-License-Identifier: Apache-2.0
// Shared test helpers: small configurations, running the CLI, counter-based random numbers,
// and the two-sample Kolmogorov–Smirnov statistic.
#pragma once
#include <Random123/philox.h>

#include <cstdint>
#include <string>
#include <vector>

#include "sparkle/config.hpp"

namespace sparkle::test {

// A configuration that bakes in well under a second: 16 x 8 x 4 texels, 4 levels.
BakeConfig small_config();

// The CLI binary built with the tests and the source tree ($SPARKLE_CLI, $SPARKLE_SOURCE_DIR
// override them).
std::string cli_path();
std::string source_dir();

struct CommandResult {
    int exit_code = -1;  // 128 + signal when killed by a signal
    std::string out, err;
};
// Runs a shell command line, capturing stdout and stderr.
CommandResult run_command(const std::string& command_line);

// A fresh empty folder under the system temp folder, removed by the caller if it wishes.
std::string make_temp_dir(const std::string& tag);

// A file's whole contents (empty if it cannot be read), and a file written with exactly `bytes`.
std::string read_bytes(const std::string& path);
void write_bytes(const std::string& path, const std::string& bytes);

// Philox4x32-10 keyed by a seed: uniform(stream, index, k) in (0, 1), a pure function of its
// arguments, as in the kernels' counter-based scheme.
class CounterRng {
public:
    explicit CounterRng(uint64_t seed);
    double uniform(uint64_t stream, uint32_t index, uint32_t k) const;
    // Standard normal via Box–Muller from uniform(stream, index, k) and (…, k + 1).
    double normal(uint64_t stream, uint32_t index, uint32_t k) const;
    // Poisson(mean) by inversion of its CDF with the uniform (stream, index, k); for mean <= 500.
    int poisson(double mean, uint64_t stream, uint32_t index, uint32_t k) const;

private:
    r123::Philox4x32::key_type key_;
};

// Σx/Σy of two paired samples (the same texels under two treatments) and its standard error by
// the delta method, sqrt(Σ(x − q y)²)/Σy.
struct RatioEstimate {
    double value, se;
};
RatioEstimate ratio_of_sums(const std::vector<double>& x, const std::vector<double>& y);

// sup |F_a − F_b| of two samples (copied and sorted inside).
double ks_statistic(std::vector<double> a, std::vector<double> b);
// The two-sample KS critical value at significance 0.001: 1.949 sqrt((n + m) / (n m)).
double ks_critical_001(size_t n, size_t m);

}  // namespace sparkle::test

namespace sparkle::test {
// %.9g: enough digits to tell floats apart in a failure message.
std::string format_precise(double x);
}  // namespace sparkle::test

#include "sparkle/lut.hpp"

namespace sparkle::test {
// A minimal shape law (2 rows, 1 column, every quantile at the conditional mean) for LUTs a test
// builds by hand: write_lut requires one.
ShapeLaw minimal_shape_law();
// The same for the light table: τ₁ = τ₂ = 1 at two nodes.
LightTable minimal_light_table();
// A texel of a LUT's grid and its mean sparkle count (physical: the stored N times c_l).
struct Texel {
    int level = 0, k = 0, j = 0, i = 0;
    double count = 0;
};
// The level-`level` texel whose N is closest to `target` in ratio.
Texel find_texel(const Lut& lut, int level, double target);
// The level-`level` texel whose cell centre is nearest to the air directions l and v (largest
// l·l_c + v·v_c).
Texel find_texel_near(const Lut& lut, int level, const double l[3], const double v[3]);
// The air directions of texel t's cell centre; false beyond the critical cone (no real pair).
bool texel_directions(const BakeConfig& c, const Texel& t, double l[3], double v[3]);
}  // namespace sparkle::test

namespace sparkle::test {
// A file that lies about its grid: the header of a LUT written by write_lut (every sparkle
// attribute) with `config_text` as its sparkleConfig, a data window of width x height and, where
// `config_text` parses, the sparkleThetaHRes/ThetaDRes/PhiDRes/Levels attributes of that
// configuration. With `pixels`, every pixel is written (0); without, none is (the offset table
// stays zero: an incomplete file).
void write_crafted_lut(const std::string& path, const std::string& config_text, int width, int height,
                       bool pixels = true);
// The sparkleConfig text of a small valid LUT (small_config()).
std::string small_config_text();

// An integer literal of a shader harness: decimal or hex, optional u suffix, or "a - b".
int64_t parse_shader_int(std::string text);
// The direction-keyed rows of a shader harness (SPK_TEST_KEYED, docs/lut-format.md §9's second
// table) against the consumer's cell_hash / direction_keyed_hash / draw_uniform and the document;
// the messages name `language`. Returns the number of rows checked.
int check_keyed_known_answers(const std::string& shader_source, const std::string& language);
}  // namespace sparkle::test
