// SPDX-License-Identifier: Apache-2.0
// The shared model header (kernels/sparkle_model.h) compiled on the host twice: in double, the
// reference the kernels are tested against, and in float, the kernels' own precision.
#pragma once
#include <cmath>

namespace sparkle {

// clang-format off: one `using` list, as the kernels see their maths functions.
#define SPARKLE_MODEL_NAMESPACE_BODY \
    using std::acos;                 \
    using std::asin;                 \
    using std::atan2;                \
    using std::cos;                  \
    using std::erfc;                 \
    using std::exp;                  \
    using std::expm1;                \
    using std::floor;                \
    using std::fmax;                 \
    using std::fmin;                 \
    using std::log;                  \
    using std::log1p;                \
    using std::pow;                  \
    using std::sin;                  \
    using std::sqrt;
// clang-format on

namespace ref_double {
SPARKLE_MODEL_NAMESPACE_BODY
using real = double;
#define SPARKLE_REAL_DOUBLE
#include "sparkle_model.h"
#include "flake_sim.h"
#include "sum_reference.h"
#undef SPARKLE_REAL_DOUBLE
}  // namespace ref_double

namespace ref_float {
SPARKLE_MODEL_NAMESPACE_BODY
using real = float;
#include "sparkle_model.h"
#include "flake_sim.h"
#include "sum_reference.h"
}  // namespace ref_float

#undef SPARKLE_MODEL_NAMESPACE_BODY
#undef RL
#undef SPK_EPSILON

constexpr int kQuantileCount = SPK_QUANTILES;
constexpr int kChannelCount = SPK_CHANNELS;

}  // namespace sparkle
