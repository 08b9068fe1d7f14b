// SPDX-License-Identifier: Apache-2.0
// The visible fraction of an aligned metal flake under shared occluders (docs/model.md §4): a
// flake is an extended disc, so occluders hide it partly or wholly, and its flux is a random
// fraction φ of its area, with a mass at zero. The mean of φ at depth z is the point visibility
// V(z) (spk_visibility); its law is found here by simulating the Boolean model that V(z) assumes
// — horizontal disc footprints of area c̄S, Poisson centres above the flake, the way in and the
// way out the footprints' two copies h·Δ apart — once per bake, on a grid of separations Δ.
#pragma once
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "sparkle/paint_laws.hpp"

namespace sparkle {

struct VisibleFractionTable {
    std::vector<double> separation;  // Δ of each node, 0 … Δ_max, equally spaced
    std::vector<double> hidden;      // h = P(φ = 0): aligned flakes that no sample point sees
    std::vector<double> ratio;       // E[s²φ²] / E[sφ]², s = S/<S> (one sparkle's second moment)
    std::vector<double> mean;        // E[sφ] (= <V>: a check of the simulation, not used)
    int flakes = 0, points = 0;      // simulated flakes per node, sample points per flake
    int classes = 0;                 // size classes: equal shares of the diameter law, smallest first
    std::vector<double> histogram;   // [node][class][seen − 1]: share of all aligned flakes that are
                                     // in the class and have `seen` (1 … points) points seen
    // The same tables from `replicates` interleaved parts of the flakes (flake f in part f mod
    // replicates, each part stratified over the whole depth range): their spread estimates the
    // table's sampling error. Empty unless asked for.
    std::vector<VisibleFractionTable> replicates;
    double sampling_error = INFINITY;  // visible_law_sampling_error's estimate, where one was made
};

// Simulated flakes per separation node of a bake's visible-fraction table: the first try, the
// most, the fewest (where the occluders cost more than the budget), the budget of occluders
// placed in one simulation (about 3 s on two 2020s cores), and the replicates that estimate the
// sampling error (visible_law_sampling_error). The hidden share's standard error is
// √(h(1 − h)/flakes), the law of one visible sparkle's about 1/√(flakes(1 − h)).
constexpr int kVisibleFractionFlakesFirst = 1 << 16;
constexpr int kVisibleFractionFlakesMost = 1 << 22;
constexpr int kVisibleFractionFlakesLeast = 1 << 10;
constexpr double kVisibleFractionOccluderBudget = double(1 << 26);
constexpr int kVisibleFractionReplicates = 8;

// Size classes of the visible-fraction histograms.
constexpr int kVisibleFractionClasses = 64;

// `flakes` per node (rounded up to a power of two), depths and diameters stratified, the same occluders at every node (common
// random numbers, so the table is smooth in Δ); deterministic. coverage = D·H (flakes per mm²),
// lengths in mm.
VisibleFractionTable visible_fraction_table(const DiameterLaw& diameters, double flakes_per_area,
                                            double layer_thickness, double area_factor, double separation_max,
                                            int nodes, int flakes, int points = 64, int replicates = 0);

// One visible sparkle's flux at one node, Y = sφ / E[sφ | φ > 0], as masses on a lattice.
//   Within a size class the visible fraction is taken independent of the size: then Y's law is the
//   mixture F_Y(y) = Σ_{c,k} w_{c,k} F_{s|c}(y·E[sφ | φ>0]·P/k) / (1 − h) over the classes c and
//   the counts k of points seen (of P), with each class's size law F_{s|c} exact — the sizes' tails
//   are not sampled, only φ. (Re-pairing the simulated φ with sizes at random within each of 16
//   classes moved the compound law of 131 072 flakes by at most 0.003 of the 0.1–0.9 spread at
//   N = 1, within one class by 0.06; 64 classes are used.)
//   masses[m]: the mass of Y in [(m − ½)step, (m + ½)step); moment[j] = E[Y^j] of that lattice
//   (each cell's mass uniform over it), j ≤ 4, divided by E[Y]^j.
struct VisibleSparkleLaw {
    double hidden = 0, step = 0;
    std::vector<double> masses;
    double moment[5] = {};
};
VisibleSparkleLaw visible_sparkle_law(const DiameterLaw& diameters, const VisibleFractionTable& table, int node,
                                      double step);

// The estimated sampling error of the laws of one visible sparkle built from `table` (lattice
// `step`), as the shape table's quantile error is measured (a fraction of the 0.1–0.9 spread of
// the sum X | K ≥ 1): the worst, over the nodes and the stored levels, of the standard error of a
// quantile of the sum at N = 0.001 — where the sum is one sparkle and the error is largest; it
// falls with N — estimated from the table's replicates as sd / √replicates. Needs ≥ 2 replicates.
double visible_law_sampling_error(const DiameterLaw& diameters, const VisibleFractionTable& table, double step);

// A bake's table: simulated with kVisibleFractionFlakesFirst flakes, then with as many more (a
// power of two, up to kVisibleFractionFlakesMost, or fewer where that many would place more than
// kVisibleFractionOccluderBudget occluders) as the first estimate of the sampling error says
// will bring it to `sampling_target`, and again while it stays above; sampling_error holds the
// final estimate (above the target only at the most flakes). `nodes_refined` > 0: the table
// again at that many nodes with the same flakes (for checks between the bake's nodes); the flakes
// are chosen at the bake's SPK_HIDDEN_NODES nodes. Kept in `cache_dir` (when not empty, see
// visible_fraction_store.hpp) under a key of every input, and read from there when present.
VisibleFractionTable bake_visible_fraction_table(const DiameterLaw& diameters, double flakes_per_area,
                                                 double layer_thickness, double area_factor, double separation_max,
                                                 double sampling_target, double step, int nodes_refined = 0,
                                                 const std::string& cache_dir = "");

// The visible fraction of one aligned flake of the given diameter and depth (mm) at separation Δ,
// in its own occluder field, stream (key, index): the law the table summarises, for tests that
// simulate the per-pixel algorithm with it.
double visible_fraction_sample(const DiameterLaw& diameters, double flakes_per_area, double layer_thickness,
                               double area_factor, double diameter, double depth, double separation, uint32_t key,
                               uint32_t index, int points = 64);

}  // namespace sparkle
