// SPDX-License-Identifier: Apache-2.0
// The LUT's statistics against the explicit-occluder ground truth (kernels/flake_sim.h with
// Occlusion::Shared: occluding flakes placed explicitly, exact rays from points of each aligned
// flake toward the source and the eye) for the default, coarse and pearl paints at the specular
// peak, off the peak and toward grazing, in both readings of occlusion (--occlusion shared and
// independent). The model is evaluated at the exact direction (the double reference, no grid
// interpolation) and drawn through the reference consumer's recipe. Printed per case: the ground
// truth's mean, variance and P0 against the model's, and the two-sample KS distance of the
// footprint sums with its 0.001 critical value. The truth twice: the flake layer's top is the resin
// surface (parts of tilted flakes sticking out of it block nothing), or a clear coat lies above it
// (they block, as the model's full footprints assume). Usage: occlusion_accuracy [texels per case]
// (default 20000). docs/accuracy.md quotes its output.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "sparkle/bake_setup.hpp"
#include "sparkle/consumer.hpp"
#include "sparkle/flake_simulator.hpp"
#include "sparkle/statistics.hpp"

using namespace sparkle;

namespace {

void direction(double theta_deg, double phi_deg, double out[3]) {
    double t = theta_deg * M_PI / 180, p = phi_deg * M_PI / 180;
    out[0] = std::sin(t) * std::cos(p);
    out[1] = std::sin(t) * std::sin(p);
    out[2] = std::cos(t);
}

// The model's statistics of one (l, v) at one level, as the consumer's TexelStats.
TexelStats model_stats(const BakeSetup& setup, const double l[3], const double v[3], int level) {
    const auto& p = setup.params_double;
    auto g = ref_double::spk_geometry(p.resin_index, l[0], l[1], l[2], v[0], v[1], v[2]);
    double base[kChannelCount], depth[3], out[kChannelCount];
    ref_double::spk_texel_moments(&p, g, p.base_footprint, base, depth);
    ref_double::spk_level_statistics(&p, setup.shape.values.data(), base, depth, 0, level, 1.0, out);
    TexelStats s;
    s.count = out[SPK_CH_N];
    s.p0 = out[SPK_CH_P0];
    for (int c = 0; c < 3; ++c) {
        s.mean[c] = out[SPK_CH_MEAN + c];
        s.sparkle[c] = out[SPK_CH_SPARKLE + c];
        s.var[c] = out[SPK_CH_VAR + c];
    }
    for (int q = 0; q < kQuantileCount; ++q) s.quantile[q] = out[SPK_CH_QUANTILE + q];
    return s;
}

struct Moments {
    double mean, var, zero;
};
Moments moments_of(const std::vector<double>& x) {
    double s = 0, s2 = 0, zero = 0;
    for (double v : x) s += v, s2 += v * v, zero += v == 0;
    double m = s / x.size();
    return {m, s2 / x.size() - m * m, zero / x.size()};
}

}  // namespace

int main(int argc, char** argv) {
    unsigned texels = argc > 1 ? unsigned(std::atoi(argv[1])) : 20000;
    struct Paint {
        const char* name;
        BakeConfig config;
    };
    std::vector<Paint> paints(3);
    paints[0].name = "default";
    paints[1].name = "coarse";
    paints[1].config.flake_density = 2000;
    paints[1].config.diameter_mean = 35;
    paints[1].config.diameter_spread = 8;
    paints[1].config.tilt_spread = 6;
    paints[1].config.layer_thickness = 30;
    paints[2].name = "pearl";
    paints[2].config.flake_kind = "interference";
    paints[2].config.flake_density = 8000;
    paints[2].config.diameter_spread = 5;
    paints[2].config.tilt_spread = 10;
    paints[2].config.layer_thickness = 20;
    struct Where {
        const char* name;
        double theta_l, theta_v, phi;
    };
    const Where places[] = {{"peak 45/45", 45, 45, 180},
                            {"off peak 30/60", 30, 60, 180},
                            {"grazing 75/75", 75, 75, 180}};
    const double critical = ks_critical_001(texels, texels);
    std::printf(
        "texels per case %u; KS critical %.4f; level 3; G channel; truth = explicit occluders (64 points per flake)\n",
        texels, critical);
    std::printf("| paint | where | truth's layer top | reading | N | truth/model mean | truth/model var | P0 truth | "
                "P0 model | KS D |\n");
    std::printf("|---|---|---|---|---|---|---|---|---|---|\n");
    unsigned seed = 1;
    for (const Paint& paint : paints)
        for (const Where& w : places) {
            double l[3], v[3];
            direction(w.theta_l, 0, l);
            direction(w.theta_v, w.phi, v);
            const int level = 3;
            for (const char* top : {"resin", "clear coat"}) {
                FlakeSimOptions truth_options;
                truth_options.occlusion = Occlusion::Shared;
                if (std::string(top) == "clear coat") truth_options.occluders.clear_coat = 0.1;  // 100 µm: all of it
                FlakeSimulation truth = simulate_flakes(paint.config, l, v, level, texels, seed, truth_options);
                std::vector<double> t(texels);
                for (unsigned i = 0; i < texels; ++i) t[i] = truth.luminance[i][1];
                Moments mt = moments_of(t);
                for (std::string reading : {"shared", "independent"}) {
                    BakeConfig c = paint.config;
                    c.occlusion = reading == "independent" ? "independent" : "shared";
                    BakeSetup setup = prepare_bake(c);
                    TexelStats s = model_stats(setup, l, v, level);
                    std::vector<double> drawn(texels);
                    for (unsigned i = 0; i < texels; ++i) {
                        double rgb[3];
                        LutSampler::draw(s,
                                         cell_uniform(int32_t(i % 1000), int32_t(i / 1000), uint32_t(level), seed + 7),
                                         rgb);
                        drawn[i] = rgb[1];
                    }
                    std::printf("| %s | %s | %s | %s | %.3f | %.3f | %.3f | %.4f | %.4f | %.4f |\n", paint.name, w.name,
                                top, reading.c_str(), s.count, mt.mean / s.mean[1], mt.var / s.var[1], mt.zero, s.p0,
                                ks_statistic(t, drawn));
                    std::fflush(stdout);
                }
            }
            ++seed;
        }
    return 0;
}
