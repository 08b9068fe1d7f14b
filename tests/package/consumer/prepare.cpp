// SPDX-License-Identifier: Apache-2.0
// The bake's setup for a small paint: validation and the sum's shape table.
#include <cstdio>

#include "sparkle/bake_setup.hpp"

int main() {
    sparkle::BakeConfig c;
    c.occlusion = "independent";
    if (!sparkle::validate(c).empty()) return 1;
    sparkle::BakeSetup s = sparkle::prepare_bake(c);
    std::printf("shape table: %d rows x %d columns\n", s.shape.n_count, s.shape.depth_count);
    return s.shape.n_count > 0 ? 0 : 1;
}
