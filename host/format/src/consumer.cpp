// SPDX-License-Identifier: Apache-2.0
#include "sparkle/consumer.hpp"

#include <algorithm>
#include <cmath>

namespace sparkle {

HalfDiffAngles half_diff_angles(const double l[3], const double v[3]) {
    double h[3] = {l[0] + v[0], l[1] + v[1], l[2] + v[2]};
    double len = std::sqrt(h[0] * h[0] + h[1] * h[1] + h[2] * h[2]);
    for (double& x : h) x /= len;
    double theta_h = std::atan2(std::sqrt(h[0] * h[0] + h[1] * h[1]), h[2]);
    double phi_h = std::atan2(h[1], h[0]);
    // d = R_y(−θ_h) R_z(−φ_h) l: the light direction in the frame whose pole is h.
    double c = std::cos(phi_h), s = std::sin(phi_h);
    double x = c * l[0] + s * l[1], y = -s * l[0] + c * l[1], z = l[2];
    double ct = std::cos(theta_h), st = std::sin(theta_h);
    double dx = ct * x - st * z, dz = st * x + ct * z;
    HalfDiffAngles a;
    a.theta_h = theta_h;
    a.theta_d = std::acos(std::clamp(dz, -1.0, 1.0));
    a.phi_d = std::fabs(std::atan2(y, dx));
    return a;
}

uint32_t hash32(uint32_t x) {
    x ^= x >> 16;
    x *= 0x7feb352dU;
    x ^= x >> 15;
    x *= 0x846ca68bU;
    x ^= x >> 16;
    return x;
}

uint32_t cell_hash(int32_t x, int32_t y, uint32_t level, uint32_t seed) {
    uint32_t h = hash32(seed ^ kCellHashOffset);
    h = hash32(h ^ level);
    h = hash32(h ^ uint32_t(x));
    return hash32(h ^ uint32_t(y));
}

double cell_uniform(int32_t x, int32_t y, uint32_t level, uint32_t seed) {
    return ((cell_hash(x, y, level, seed) >> 8) + 0.5) * (1.0 / 16777216.0);
}

DrawUniform draw_uniform(uint32_t h) {
    DrawUniform u;
    u.coarse = double(h >> 8);
    u.fine = ((hash32(h ^ kFineHashOffset) >> 8) + 0.5) * (1.0 / 16777216.0);
    return u;
}

DrawUniform draw_uniform(int32_t x, int32_t y, uint32_t level, uint32_t seed) {
    return draw_uniform(cell_hash(x, y, level, seed));
}

double direction_cell_side(double source_radius) {
    return double(kDirectionSidePerRadius * float(source_radius));  // in float, as the shaders
}

void direction_lattice(uint32_t cell_hash, const double half_object[3], double side, int32_t d[3]) {
    // As the shaders, in float: h·(1/√(h·h))/a + o. A vector whose squared length lies outside
    // (10⁻³⁰, 10³⁰), zero or not finite included (no pair above the surface has one), keys cell ⌊o⌋ = 0.
    const float h[3] = {float(half_object[0]), float(half_object[1]), float(half_object[2])};
    const float len2 = h[0] * h[0] + h[1] * h[1] + h[2] * h[2];
    const bool usable = len2 > 1e-30f && len2 < 1e30f;
    const float inverse = usable ? 1.0f / std::sqrt(len2) : 0.0f;
    for (int i = 0; i < 3; ++i) {
        const float offset = float(((hash32(cell_hash ^ kDirectionHashOffsets[i]) >> 8) + 0.5) * (1.0 / 16777216.0));
        d[i] = int32_t(std::floor((usable ? h[i] * inverse / float(side) : 0.0f) + offset));
    }
}

uint32_t direction_keyed_hash(uint32_t cell_hash, const int32_t d[3]) {
    uint32_t h = hash32(cell_hash ^ uint32_t(d[0]));
    h = hash32(h ^ uint32_t(d[1]));
    return hash32(h ^ uint32_t(d[2]));
}

double arrival(const DrawUniform& u) { return -std::log1p(-u.value()); }

float arrival_float(const DrawUniform& u) {
    const float x = (float(u.coarse) + float(u.fine)) * (1.0f / 16777216.0f);
    if (x < 0.05f) return x * (1.0f + x * (0.5f + x * (1.0f / 3.0f + x * (0.25f + x * (0.2f + x / 6.0f)))));
    return -std::log(((16777216.0f - float(u.coarse)) - float(u.fine)) * (1.0f / 16777216.0f));
}

double source_irradiance(double radius, double cos_theta) {
    const double s2 = std::sin(radius) * std::sin(radius);
    return M_PI * s2 * ref_double::spk_source_cosine(s2, cos_theta);
}

void light_transmittances(const LightTable& table, double cos_l, double t, double* tau1, double* tau2) {
    // x = 1 − √(1 − θ_l/90°), the nodes' coordinate (docs/lut-format.md §5)
    const double theta = std::clamp(std::acos(std::clamp(cos_l, 0.0, 1.0)) / (M_PI / 2), 0.0, 1.0);
    const double x = (1 - std::sqrt(1 - theta)) * (table.nodes - 1);
    const int j0 = std::min(int(x), table.nodes - 2);
    const double f = x - j0;
    const float* v = table.values.data() + 2 * size_t(j0);
    *tau1 = (v[0] + f * (v[2] - v[0])) * t;
    *tau2 = (v[1] + f * (v[3] - v[1])) * t * t;
}

AirFactors air_factors(const Lut& lut, double cos_l, double cos_v) {
    const BakeConfig& c = lut.config;
    const double rho = c.source_diameter * M_PI / 360, s2 = std::sin(rho) * std::sin(rho);
    AirFactors f;
    f.light = ref_double::spk_source_cosine(s2, cos_l);
    light_transmittances(lut.light, cos_l, ref_double::spk_transmittance(c.resin_index, f.light), &f.tau1, &f.tau2);
    f.t_v = ref_double::spk_transmittance(c.resin_index, cos_v);
    return f;
}

void apply_air_factors(const AirFactors& f, TexelStats& s) {
    const double t = f.tau1 * f.t_v, t2 = f.tau2 * f.t_v * f.t_v;
    s.count *= f.light;
    s.p0 = std::exp(-s.count);
    for (int ch = 0; ch < 3; ++ch) {
        s.mean[ch] *= t;
        s.sparkle[ch] = f.light > 0 ? s.sparkle[ch] * t / f.light : 0;
        s.var[ch] = f.light > 0 ? s.var[ch] * t2 / f.light : 0;
    }
}

void shape_quantiles(const ShapeLaw& law, double count, double coordinate, double q[kQuantileCount]) {
    ref_double::spk_shape_table_quantiles(law.values.data(), law.rows, law.columns, law.log_n_min, law.log_n_step,
                                          law.coordinate_min, law.coordinate_step, count, coordinate, q);
}

bool texel_air_directions(const BakeConfig& c, int i, int j, int k, double l[3], double v[3]) {
    const double n = c.resin_index;
    double li[3], vi[3];
    ref_double::spk_texel_resin_directions(n, lut_axes(c), i, j, k, li, vi);
    const double cl = ref_double::spk_air_cosine(n, li), cv = ref_double::spk_air_cosine(n, vi);
    l[0] = n * li[0], l[1] = n * li[1], l[2] = cl;
    v[0] = n * vi[0], v[1] = n * vi[1], v[2] = cv;
    return cl > 0 && cv > 0 && li[2] > 0 && vi[2] > 0;
}

LutSampler::LutSampler(Lut lut) : lut_(std::move(lut)), axes_(lut_axes(lut_.config)) {}

void LutSampler::coordinates(const double l[3], const double v[3], double coord[3]) const {
    // The refracted directions' half/difference angles (docs/lut-format.md §4), then the axes'
    // inverses (§3): θ_h' = R u^p, θ_d' = asin(sin(D u)/n), φ_d' = π u.
    const double n = lut_.config.resin_index;
    double li[3], vi[3];
    ref_double::spk_refract_in(n, l, li);
    ref_double::spk_refract_in(n, v, vi);
    HalfDiffAngles a = half_diff_angles(li, vi);
    coord[0] = std::pow(a.theta_h / axes_.theta_h_max, 1 / axes_.warp) * (axes_.res_theta_h - 1);
    coord[1] = std::asin(std::min(1.0, n * std::sin(a.theta_d))) / axes_.theta_d_air_max * (axes_.res_theta_d - 1);
    coord[2] = a.phi_d / M_PI * (axes_.res_phi_d - 1);
}

// Beyond the last node by more than 10⁻³ of the axis, as the shaders decide it (their float atan
// may be thousands of ulp off: Vulkan allows 4096): over the whole hemisphere no pair is,
// θ_h' ≤ θ_c and θ_d' ≤ θ_c; within the margin the clamp moves a lookup by less than 10⁻³ of the axis.
bool LutSampler::beyond_domain(const double coord[3]) const {
    const double slack = 1 + 1e-3;
    return coord[0] > (axes_.res_theta_h - 1) * slack || coord[1] > (axes_.res_theta_d - 1) * slack;
}

bool LutSampler::outside_domain(const double l[3], const double v[3]) const {
    if (l[2] <= 0 || v[2] <= 0) return false;
    double coord[3];
    coordinates(l, v, coord);
    return beyond_domain(coord);
}

TexelStats LutSampler::lookup(const double l[3], const double v[3], int level) const {
    const BakeConfig& c = lut_.config;
    TexelStats s;
    if (l[2] <= 0 || v[2] <= 0) return s;
    // Continuous texel coordinates; texel i is at coordinate i (docs/lut-format.md §3).
    double coord[3];
    coordinates(l, v, coord);
    s.outside_domain = beyond_domain(coord);
    int res[3] = {c.theta_h_res, c.theta_d_res, c.phi_d_res};
    int lo[3], hi[3];
    double f[3];
    for (int d = 0; d < 3; ++d) {
        double x = std::clamp(coord[d], 0.0, double(res[d] - 1));
        lo[d] = std::min(int(x), res[d] - 1);
        hi[d] = std::min(lo[d] + 1, res[d] - 1);
        f[d] = x - lo[d];
    }
    level = std::clamp(level, 0, c.levels - 1);
    double values[kChannelCount] = {};
    for (int corner = 0; corner < 8; ++corner) {
        int i = corner & 1 ? hi[0] : lo[0], j = corner & 2 ? hi[1] : lo[1], k = corner & 4 ? hi[2] : lo[2];
        double w = (corner & 1 ? f[0] : 1 - f[0]) * (corner & 2 ? f[1] : 1 - f[1]) * (corner & 4 ? f[2] : 1 - f[2]);
        if (w == 0) continue;
        size_t t = lut_.texel_index(level, k, j, i);
        for (int ch = 0; ch < kChannelCount; ++ch) values[ch] += w * lut_.value(ch, t);
    }
    s.count = values[SPK_CH_N];
    for (int ch = 0; ch < 3; ++ch) {
        s.mean[ch] = values[SPK_CH_MEAN + ch];
        s.sparkle[ch] = values[SPK_CH_SPARKLE + ch];
        s.var[ch] = values[SPK_CH_VAR + ch];
    }
    // The air factors, exact at this pixel; p0 = e^{−N} of the interpolated N, as the draw uses
    // (the P0 channel interpolated differs from it off texel centres, by up to 0.78 near the peak).
    apply_air_factors(air_factors(lut_, l[2], v[2]), s);
    // The law of the sum at this pixel's own N and shape coordinate, not the quantile channels
    // interpolated: N changes by orders of magnitude across a cell near the horizon.
    s.shape_coordinate = values[SPK_CH_SHAPE];
    shape_quantiles(lut_.shape, s.count, s.shape_coordinate, s.quantile);
    return s;
}

TexelStats LutSampler::texel(int level, int k, int j, int i, double l[3], double v[3]) const {
    TexelStats s;
    if (!texel_air_directions(lut_.config, i, j, k, l, v)) return s;
    const size_t t = lut_.texel_index(level, k, j, i);
    s.count = lut_.value(SPK_CH_N, t);
    for (int ch = 0; ch < 3; ++ch) {
        s.mean[ch] = lut_.value(SPK_CH_MEAN + ch, t);
        s.sparkle[ch] = lut_.value(SPK_CH_SPARKLE + ch, t);
        s.var[ch] = lut_.value(SPK_CH_VAR + ch, t);
    }
    for (int q = 0; q < kQuantileCount; ++q) s.quantile[q] = lut_.value(SPK_CH_QUANTILE + q, t);
    s.shape_coordinate = lut_.value(SPK_CH_SHAPE, t);
    apply_air_factors(air_factors(lut_, l[2], v[2]), s);
    return s;
}

// The base cell is the header's float s₀ (sparkleBaseTexel) and Σ₀ (sparkleBaseFootprint), as a
// shader reads them, not the configuration's decimal base-texel: one value, so that the consumer
// and the shaders put a position in the same cell.
double LutSampler::base_texel() const { return double(float(lut_.config.base_texel)); }
double LutSampler::base_footprint() const { return double(float(level_footprint(lut_.config, 0))); }

double LutSampler::level_of_footprint(double footprint) const {
    double base = base_footprint();
    double level = 0.5 * std::log2(std::max(footprint, 1e-300) / base);
    return std::clamp(level, 0.0, double(lut_.config.levels - 1));
}

void LutSampler::draw(const TexelStats& s, double u, double rgb[3]) {
    rgb[0] = rgb[1] = rgb[2] = 0;
    double any = -std::expm1(-s.count);  // 1 − P0 without cancellation
    if (!(u < any)) return;
    const auto& levels = quantile_levels();
    double w = u / any, x;
    if (w <= levels[0]) {
        x = s.quantile[0];
    } else if (w >= levels[kQuantileCount - 1]) {
        x = s.quantile[kQuantileCount - 1];
    } else {
        int i = int(std::upper_bound(levels.begin(), levels.end(), w) - levels.begin()) - 1;
        double f = (w - levels[i]) / (levels[i + 1] - levels[i]);
        x = s.quantile[i] + f * (s.quantile[i + 1] - s.quantile[i]);
    }
    // E[X] of what is sampled; the sum is the mean times the unit-mean factor X / E[X].
    double mean_x = any * ref_double::spk_sampled_mean(levels.data(), s.quantile);
    if (!(mean_x > 0)) return;
    for (int c = 0; c < 3; ++c) rgb[c] = s.mean[c] * x / mean_x;
}

double LutSampler::pixel_arrival(double footprint, double x_mm, double y_mm, const double half_object[3],
                                 uint32_t seed) const {
    const double level = level_of_footprint(footprint);
    const int k = int(std::floor(level));
    const double f = level - k;
    const double side = direction_cell_side(double(float(lut_.config.source_diameter * M_PI / 360)));
    auto level_arrival = [&](int j) {
        const double s = base_texel() * std::ldexp(1.0, j);
        const uint32_t h = cell_hash(int32_t(std::floor(x_mm / s)), int32_t(std::floor(y_mm / s)), uint32_t(j), seed);
        int32_t d[3];
        direction_lattice(h, half_object, side, d);
        return arrival(draw_uniform(direction_keyed_hash(h, d)));
    };
    const double fine = level_arrival(k);
    if (!(f > 0) || k + 1 >= lut_.config.levels) return fine;
    return std::min(fine / (1 - f), level_arrival(k + 1) / f);
}

void LutSampler::shade(const double l[3], const double v[3], const double half_object[3], double footprint, double x_mm,
                       double y_mm, uint32_t seed, double delta[3]) const {
    const double e = pixel_arrival(footprint, x_mm, y_mm, half_object, seed);
    // Any level's texels give the same law once scaled to the pixel's footprint (the bake scales
    // level 0's by 4^k); ⌊ℓ⌋'s are read.
    const int k = int(std::floor(level_of_footprint(footprint)));
    TexelStats s = lookup(l, v, k);
    // The law of the pixel's own footprint Σ, not of the level's cell (docs/lut-format.md §8
    // step 5): N grows with the area summed (level k's texel holds Σ_k = Σ₀·4^k), one sparkle's
    // share of the pixel and the variance of the pixel's mean shrink with it, the mean does not,
    // and the shape law is read at the scaled N. (The cell's own law showed each pixel a sum over
    // Σ_k or 4Σ_k around its Σ: too many dark and too many bright pixels against the
    // explicit-flake truth, docs/rendering.md.)
    const double scale = footprint / (base_footprint() * std::ldexp(1.0, 2 * k));
    s.count *= scale;
    s.p0 = std::exp(-s.count);
    for (int c = 0; c < 3 && scale > 0; ++c) {
        s.sparkle[c] /= scale;
        s.var[c] /= scale;
    }
    shape_quantiles(lut_.shape, s.count, s.shape_coordinate, s.quantile);
    double sum[3];
    draw(s, -std::expm1(-e), sum);  // u = 1 − e^{−E}: present iff E < N
    for (int c = 0; c < 3; ++c) delta[c] = sum[c] - s.mean[c];
}

}  // namespace sparkle
