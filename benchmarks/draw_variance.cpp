// SPDX-License-Identifier: Apache-2.0
// The variance of what an engine draws (the recipe of docs/lut-format.md, LutSampler::draw) against
// the LUT's var.RGB, at texel centres: the cost of representing the sum's law by 20 quantile nodes
// with constant tails (docs/lut-format.md, sec. 11). For every 31st texel whose mean.G exceeds 1e-3
// of the peak, the draw is integrated over 10^5 midpoints u in (0, p), p = 1 − e^{−N}.
//     draw_variance [CONFIG.toml | interference]   (default: the default paint)
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "sparkle/baker.hpp"
#include "sparkle/consumer.hpp"

using namespace sparkle;

int main(int argc, char** argv) {
    setenv("OCL_ICD_VENDORS", "/etc/OpenCL/vendors/pocl.icd", 0);
    BakeConfig c;
    if (argc > 1 && std::string(argv[1]) == "interference") {
        c.flake_kind = "interference";
    } else if (argc > 1) {
        std::ifstream file(argv[1]);
        if (!file) {
            std::fprintf(stderr, "draw_variance: cannot read %s\n", argv[1]);
            return 1;
        }
        std::stringstream text;
        text << file.rdbuf();
        c = config_from_toml(text.str(), c);
    }
    Lut lut = bake(c);
    const LutSampler sampler(lut);
    size_t n = lut.texel_count();
    // The texels' physical statistics at their centres (the stored ones are reduced by the air
    // factors, docs/lut-format.md §5); those beyond the critical cone stand for no real pair.
    std::vector<TexelStats> stats(n);
    for (size_t t = 0; t < n; ++t) {
        const int i = int(t % c.theta_h_res), j = int(t / c.theta_h_res % c.theta_d_res);
        const int k = int(t / c.theta_h_res / c.theta_d_res % c.phi_d_res), level = int(t / lut.texels_per_level());
        double l[3], v[3];
        stats[t] = sampler.texel(level, k, j, i, l, v);
    }
    double peak = 0;
    for (size_t t = 0; t < n; ++t) peak = std::max(peak, stats[t].mean[1]);
    double worst[3] = {0, 0, 0}, sum[3] = {0, 0, 0}, worst_count = 0;
    int texels = 0;
    const int kSteps = 100000;
    for (size_t t = 0; t < n; t += 31) {
        if (stats[t].mean[1] < 1e-3 * peak) continue;
        const TexelStats& s = stats[t];
        double p = -std::expm1(-s.count), m1[3] = {0, 0, 0}, m2[3] = {0, 0, 0};
        for (int i = 0; i < kSteps; ++i) {  // only u < p draws a sparkle
            double rgb[3];
            LutSampler::draw(s, p * (i + 0.5) / kSteps, rgb);
            for (int k = 0; k < 3; ++k) m1[k] += rgb[k] * p / kSteps, m2[k] += rgb[k] * rgb[k] * p / kSteps;
        }
        ++texels;
        for (int k = 0; k < 3; ++k) {
            double e = std::fabs((m2[k] - m1[k] * m1[k]) / s.var[k] - 1);
            if (e > worst[k] && k == 1) worst_count = s.count;
            worst[k] = std::max(worst[k], e);
            sum[k] += e;
        }
    }
    std::printf("%d texels: drawn variance vs var: R max %.1f %% (mean %.1f %%), G max %.1f %% (mean %.1f %%), "
                "B max %.1f %% (mean %.1f %%); G's worst at N = %.3g\n",
                texels, 100 * worst[0], 100 * sum[0] / texels, 100 * worst[1], 100 * sum[1] / texels, 100 * worst[2],
                100 * sum[2] / texels, worst_count);
    return 0;
}
