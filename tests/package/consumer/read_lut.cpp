// SPDX-License-Identifier: Apache-2.0
// Reads a LUT and looks one direction up through the reference consumer.
#include <cstdio>

#include "sparkle/consumer.hpp"
#include "sparkle/version.hpp"

int main(int argc, char** argv) {
    if (argc != 2) return 2;
    sparkle::LutSampler sampler(sparkle::read_lut(argv[1]));
    const double l[3] = {0.6, 0.0, 0.8}, v[3] = {-0.6, 0.0, 0.8};
    sparkle::TexelStats s = sampler.lookup(l, v, 0);
    std::printf("sparkle %s: %zu texels, N at the peak %.6g\n", sparkle::kVersion, sampler.lut().texel_count(),
                s.count);
    return s.count > 0 ? 0 : 1;
}
