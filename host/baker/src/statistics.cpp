// SPDX-License-Identifier: Apache-2.0
#include "sparkle/statistics.hpp"

#include <algorithm>
#include <cmath>

namespace sparkle {

double ks_statistic(std::vector<double> a, std::vector<double> b) {
    std::sort(a.begin(), a.end());
    std::sort(b.begin(), b.end());
    size_t i = 0, j = 0;
    double d = 0;
    while (i < a.size() && j < b.size()) {
        double x = std::min(a[i], b[j]);
        while (i < a.size() && a[i] <= x) ++i;
        while (j < b.size() && b[j] <= x) ++j;
        d = std::max(d, std::fabs(double(i) / a.size() - double(j) / b.size()));
    }
    return d;
}

double ks_critical_001(size_t n, size_t m) { return 1.949 * std::sqrt(double(n + m) / (double(n) * m)); }

}  // namespace sparkle
