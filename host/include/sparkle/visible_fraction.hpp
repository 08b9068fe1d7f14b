// The visible fraction of an aligned metal flake under shared occluders (docs/model.md §4): a
// flake is an extended disc, so occluders hide it partly or wholly, and its flux is a random
// fraction φ of its area, with a mass at zero. The mean of φ at depth z is the point visibility
// V(z) (spk_visibility); its law is found here by simulating the Boolean model that V(z) assumes
// — horizontal disc footprints of area c̄S, Poisson centres above the flake, the way in and the
// way out the footprints' two copies h·Δ apart — once per bake, on a grid of separations Δ.
#pragma once
#include <cstdint>
#include <vector>

#include "sparkle/paint_laws.hpp"

namespace sparkle {

struct VisibleFractionTable {
    std::vector<double> separation;  // Δ of each node, 0 … Δ_max, equally spaced
    std::vector<double> hidden;      // h = P(φ = 0): aligned flakes that no sample point sees
    std::vector<double> ratio;       // E[s²φ²] / E[sφ]², s = S/<S> (one sparkle's second moment)
    std::vector<double> mean;        // E[sφ] (= <V>: a check of the simulation, not used)
    int flakes = 0, points = 0;      // simulated flakes per node, sample points per flake
};

// `flakes` per node (rounded up to a power of two), depths and diameters stratified, the same occluders at every node (common
// random numbers, so the table is smooth in Δ); deterministic. coverage = D·H (flakes per mm²),
// lengths in mm.
VisibleFractionTable visible_fraction_table(const DiameterLaw& diameters, double flakes_per_area,
                                            double layer_thickness, double area_factor,
                                            double separation_max, int nodes, int flakes, int points = 64);

// The visible fraction of one aligned flake of the given diameter and depth (mm) at separation Δ,
// in its own occluder field, stream (key, index): the law the table summarises, for tests that
// simulate the per-pixel algorithm with it.
double visible_fraction_sample(const DiameterLaw& diameters, double flakes_per_area, double layer_thickness,
                               double area_factor, double diameter, double depth, double separation,
                               uint32_t key, uint32_t index, int points = 64);

}  // namespace sparkle
