// SPDX-License-Identifier: Apache-2.0
// How much light the sparkle model leaves out: the default paint's explicit flake layer traced by
// Monte Carlo (sparkle/multi_bounce.hpp) for a collimated beam at θ_l = 0°, 30°, 45°, 60°, 75°.
// Energy that leaves per unit incident energy, by flake reflections k (1: what the model's sparkles
// carry when no surface internal reflection came between; 2, 3+: multiple scattering) and by
// internal reflection, and the angular spread of each part about the mirror direction. The single
// scattering is compared with the model's single-scatter albedo ∫ <L>/E cos θ_v dω_v (the double
// reference spk_texel_moments, both readings of occlusion). Substrate black for the main table (resin surface at the
// layer's top, substrate at its bottom: tilted flakes there are cut), black with whole flakes (5 µm
// of clear resin above and below the layer), then white Lambertian. Usage: multi_bounce [photons per batch] [batches] [threads]
// (defaults 20000, 32, all cores). Deterministic: seeds 1, 3 (black) and 2 (white).
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <utility>
#include <string>

#include "sparkle/bake_setup.hpp"
#include "sparkle/multi_bounce.hpp"

using namespace sparkle;

namespace {

const double kAngles[] = {0, 30, 45, 60, 75};

ref_double::SparkleParams params_for(BakeConfig c, const char* occlusion) {
    c.occlusion = occlusion;
    ShapeTable flat;
    flat.n_count = 1;
    flat.depth_count = 1;
    flat.values.assign(kQuantileCount, 1.0f);
    return make_params<ref_double::SparkleParams>(c, flat);
}

std::string pm(double v, double e) {
    char buf[64];
    std::snprintf(buf, sizeof buf, "%.4f ± %.4f", v, e);
    return buf;
}

void report(const BakeConfig& config, const MultiBounceSetup& setup, int batches, long long photons, uint64_t seed,
            int threads, bool compare_model) {
    auto shared = params_for(config, "shared"), independent = params_for(config, "independent");
    std::printf("| θ_l | surface F | k=1 (sparkle) | k=1 via IR or substrate | k=2 no IR | k=2 via IR | k≥3 no IR | "
                "k≥3 via IR |"
                " multiple M | M/(k1+M) | M <5° | M 5–15° | M 15–30° | M >30° | k1 <5° | k1 5–15° |%s\n",
                compare_model ? " model shared | model indep. |" : "");
    std::printf("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|%s\n",
                compare_model ? "---|---|" : "");
    std::string notes;
    for (double theta : kAngles) {
        auto t0 = std::chrono::steady_clock::now();
        MultiBounceResult r = trace_multi_bounce(setup, theta, batches, photons, seed, threads);
        double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        const auto& m = r.mean;
        const int G = 1;
        using T = MultiBounceTally;
        // Single scattering: one flake reflection, no internal reflection, no substrate (what the
        // model computes); multiple: every other path that met a flake.
        auto single = [](const T& t, int c) { return t.sum(1, 0, 0, -1, c); };
        auto multiple = [](const T& t, int c) {
            return t.sum(-1, -1, -1, -1, c) - t.sum(0, -1, -1, -1, c) - t.sum(1, 0, 0, -1, c);
        };
        auto k1 = r.estimate([&](const T& t) { return single(t, G); });
        auto k1other = r.estimate([&](const T& t) { return t.sum(1, -1, -1, -1, G) - single(t, G); });
        auto k2 = r.estimate([&](const T& t) { return t.sum(2, 0, -1, -1, G); });
        auto k2ir = r.estimate([&](const T& t) { return t.sum(2, 1, -1, -1, G); });
        auto k3 = r.estimate([&](const T& t) { return t.sum(3, 0, -1, -1, G); });
        auto k3ir = r.estimate([&](const T& t) { return t.sum(3, 1, -1, -1, G); });
        auto mult = r.estimate([&](const T& t) { return multiple(t, G); });
        auto share = r.estimate([&](const T& t) { return multiple(t, G) / (single(t, G) + multiple(t, G)); });
        double angle[kAngleClasses];
        for (int a = 0; a < kAngleClasses; ++a)
            angle[a] = (m.sum(-1, -1, -1, a, G) - m.sum(0, -1, -1, a, G) - m.sum(1, 0, 0, a, G)) / mult.value;
        double k1_near = m.sum(1, 0, 0, 0, G) / k1.value, k1_mid = m.sum(1, 0, 0, 1, G) / k1.value;
        std::printf("| %2.0f° | %.4f | %s | %s | %s | %s | %s | %s | %s | %.4f ± %.4f | %.3f | %.3f | %.3f | %.3f | "
                    "%.3f | %.3f |",
                    theta, m.sum(0, 0, 0, -1, G), pm(k1.value, k1.error).c_str(),
                    pm(k1other.value, k1other.error).c_str(), pm(k2.value, k2.error).c_str(),
                    pm(k2ir.value, k2ir.error).c_str(), pm(k3.value, k3.error).c_str(),
                    pm(k3ir.value, k3ir.error).c_str(), pm(mult.value, mult.error).c_str(), share.value, share.error,
                    angle[0], angle[1], angle[2], angle[3], k1_near, k1_mid);
        if (compare_model) {
            static std::map<double, std::pair<double, double>> cache;  // the same for every section
            if (!cache.count(theta))
                cache[theta] = {model_albedo(shared, theta, G), model_albedo(independent, theta, G)};
            std::printf(" %.4f | %.4f |", cache[theta].first, cache[theta].second);
        }
        std::printf("\n");
        double total = m.sum(-1, -1, -1, -1, G);
        char line[1024];
        std::snprintf(line, sizeof line,
                      "  θ_l %2.0f°: %.1f s, %d batches × %lld photons, %.0f flakes per box; left %.5f, absorbed by "
                      "flakes %.5f, by substrate %.5f, sum %.5f; flake reflections per photon %.3f, longest path "
                      "%.0f segments; RGB single %.4f %.4f %.4f, multiple %.4f %.4f %.4f\n",
                      theta, secs, r.batches, r.photons_per_batch, r.flakes_per_box, total, m.absorbed_flakes[G],
                      m.absorbed_substrate[G], total + m.absorbed_flakes[G] + m.absorbed_substrate[G], m.reflections,
                      m.segments_max, single(m, 0), single(m, 1), single(m, 2), multiple(m, 0), multiple(m, 1),
                      multiple(m, 2));
        notes += line;
        if (setup.substrate_albedo > 0) {
            std::snprintf(line, sizeof line, "           left via the substrate: k=0 %.4f, k=1 %.4f, k≥2 %.4f\n",
                          m.sum(0, -1, 1, -1, G), m.sum(1, -1, 1, -1, G),
                          m.sum(2, -1, 1, -1, G) + m.sum(3, -1, 1, -1, G));
            notes += line;
        }
    }
    std::printf("\n%s", notes.c_str());
}

}  // namespace

int main(int argc, char** argv) {
    long long photons = argc > 1 ? std::atoll(argv[1]) : 20000;
    int batches = argc > 2 ? std::atoi(argv[2]) : 32;
    int threads = argc > 3 ? std::atoi(argv[3]) : 0;
    BakeConfig config;
    MultiBounceSetup setup = multi_bounce_setup(config);
    auto t0 = std::chrono::steady_clock::now();
    std::printf("Default paint, green (550 nm), energy per unit incident energy; %d batches × %lld photons per angle,"
                " each batch its own %.1f × %.1f mm periodic box; ± one standard error over batches.\n\n",
                batches, photons, setup.box_side, setup.box_side);
    std::printf("Black substrate:\n\n");
    report(config, setup, batches, photons, 1, threads, true);
    std::printf("\nBlack substrate, whole flakes (resin surface 5 µm above the layer's top, substrate 5 µm below its"
                " bottom, as the model's <L> assumes):\n\n");
    MultiBounceSetup whole = setup;
    whole.clear_coat = whole.substrate_gap = 0.005;
    report(config, whole, batches, photons, 3, threads, true);
    std::printf("\nWhite Lambertian substrate (albedo 1), surface and substrate as in the first table:\n\n");
    setup.substrate_albedo = 1.0;
    report(config, setup, batches, photons, 2, threads, false);
    std::printf("\nTotal %.1f s\n", std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    return 0;
}
