// SPDX-License-Identifier: Apache-2.0
// Two-sample statistics for comparing the LUT's draws with a ground truth (tests, benchmarks).
#pragma once
#include <cstddef>
#include <vector>

namespace sparkle {

// Two-sample Kolmogorov–Smirnov distance sup |F_a − F_b| (ties handled by stepping past equal values).
double ks_statistic(std::vector<double> a, std::vector<double> b);
// Its critical value at significance 0.001 for sample sizes n and m (asymptotic, c = 1.949).
double ks_critical_001(size_t n, size_t m);

}  // namespace sparkle
