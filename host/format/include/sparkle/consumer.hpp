// SPDX-License-Identifier: Apache-2.0
// The reference consumer: reads a LUT and samples it exactly as docs/lut-format.md tells an engine
// to (shaders/sparkle_lut.glsl is the same recipe in GLSL). The tests judge the LUT through it.
#pragma once
#include <cstdint>

#include "sparkle/lut.hpp"
#include "sparkle/model.hpp"

namespace sparkle {

struct TexelStats {
    double count = 0, p0 = 1;
    double mean[3] = {0, 0, 0}, sparkle[3] = {0, 0, 0}, var[3] = {0, 0, 0};
    double quantile[kQuantileCount] = {};  // of X given K ≥ 1, in mean sparkles
    double shape_coordinate = 0;           // Hκ, or Δ for shared occluders
    // The pair lies beyond the LUT's angular domain (a scene-cut bake, docs/lut-format.md §3): the
    // statistics are those at the domain's edge (the coordinates clamped), not the pair's own.
    bool outside_domain = false;
};

// The half/difference angles of a (light, view) pair, unit vectors with the normal along +z;
// φ_d is folded into [0, π] (the model is symmetric under φ_d → −φ_d).
struct HalfDiffAngles {
    double theta_h, theta_d, phi_d;
};
HalfDiffAngles half_diff_angles(const double l[3], const double v[3]);

// Stable per-cell uniform number in (0, 1): a lowbias32 hash chain of seed ⊕ kCellHashOffset,
// level, x, y, then ((h >> 8) + ½)·2⁻²⁴. The offset keeps the all-zero input away from hash32's
// fixed point hash32(0) = 0.
constexpr uint32_t kCellHashOffset = 0x6a09e667U;
uint32_t hash32(uint32_t x);
uint32_t cell_hash(int32_t x, int32_t y, uint32_t level, uint32_t seed);  // the chain's final h
double cell_uniform(int32_t x, int32_t y, uint32_t level, uint32_t seed);

// The draw's uniform, 48 bits in two float-exact parts (docs/lut-format.md §8 step 4):
// coarse = h >> 8 (an integer below 2²⁴) and fine = ((h' >> 8) + ½)·2⁻²⁴ with h' =
// hash32(h ⊕ kFineHashOffset), u = (coarse + fine)·2⁻²⁴. A sparkle's presence then holds with
// probability p to p's own precision down to p ≈ 2⁻⁴⁸, where a 24-bit u made the draw's mean +1.3 %
// off at N = 10⁻⁵ and +80 % at 10⁻⁷.
constexpr uint32_t kFineHashOffset = 0x3c6ef372U;
struct DrawUniform {
    double coarse = 0, fine = 0.5 / 16777216.0;
    double value() const { return (coarse + fine) / 16777216.0; }
};
DrawUniform draw_uniform(uint32_t h);                                           // of any hash h
DrawUniform draw_uniform(int32_t x, int32_t y, uint32_t level, uint32_t seed);  // of cell_hash

// The direction key (docs/lut-format.md §8 step 4). A flake mirrors the sun into the eye only while
// the half vector stays within about ρ/2 of its fortunate one (ρ the source's angular radius), so a
// cell's draw is keyed by the lattice cell of the pixel's object-space half vector h: side
// a = (3π/8)·ρ, offset per surface cell by o_i = ((hash32(h_cell ⊕ K_i) >> 8) + ½)·2⁻²⁴ so that
// cells do not all change at once; d_i = ⌊h_i/a + o_i⌋, and the keyed hash is
// hash32(hash32(hash32(h_cell ⊕ d_x) ⊕ d_y) ⊕ d_z). The side matches the paint's decorrelation rate:
// two views δ apart share a flake with probability 1 − 2δ/(πr) + … for a fortunate disc of radius
// r = ρ/2, and a lattice of side a is crossed at the mean rate 1.5/a per unit angle.
constexpr uint32_t kDirectionHashOffsets[3] = {0xa54ff53aU, 0x510e527fU, 0x9b05688cU};
constexpr float kDirectionSidePerRadius = 1.1780972f;  // 3π/8, the float the shaders use
double direction_cell_side(double source_radius);
void direction_lattice(uint32_t cell_hash, const double half_object[3], double side, int32_t d[3]);
uint32_t direction_keyed_hash(uint32_t cell_hash, const int32_t d[3]);

// The arrival E = −ln(1 − u) ~ Exp(1) of a uniform u: the pixel holds a sparkle iff E < N, and
// u = 1 − e^{−E} picks its brightness (docs/lut-format.md §8 step 6).
double arrival(const DrawUniform& u);
// The same in the shaders' float arithmetic (spk_arrival): u = (coarse + fine)·2⁻²⁴ in float, the
// series u + u²/2 + … + u⁶/6 below 0.05, else −ln(((2²⁴ − coarse) − fine)·2⁻²⁴) (1 − u without
// rounding u to 1 first: never −ln 0).
float arrival_float(const DrawUniform& u);

// The irradiance per unit radiance of a uniform disk (spherical cap) source of angular radius
// `radius` (radians) whose centre is at cos θ = `cos_theta` from the normal: ∫ cos θ_s dω_s over
// its directions above the horizon — the E the LUT's mean, sparkle and var are per (docs/lut-format.md
// §8 step 7). π sin²ρ cos θ where the disk is wholly above the horizon, 0 wholly below, and where
// the horizon cuts it the closed form for a clipped cap (spk_source_cosine, kernels/sparkle_model.h).
double source_irradiance(double radius, double cos_theta);

// The air-side factors by which the LUT's reduced N, mean, sparkle and var become the physical
// statistics at a pair with air cosines cos θ_l, cos θ_v (docs/lut-format.md §5): the source's
// visible cosine c_l (cos θ_l where the source disk is wholly above the horizon), the light's
// transmittances τ₁, τ₂ from the LUT's light table, and T_v = T(cos θ_v).
struct AirFactors {
    double light = 0, tau1 = 0, tau2 = 0, t_v = 0;
};
// τ₁, τ₂ at cos θ_l: the light table linear in θ_l between its nodes, times t = T(c_l) and t².
void light_transmittances(const LightTable& table, double cos_l, double t, double* tau1, double* tau2);
AirFactors air_factors(const Lut& lut, double cos_l, double cos_v);
// N ×c_l, mean ×τ₁T_v, sparkle ×τ₁T_v / c_l, var ×τ₂T_v² / c_l; p0 = e^{−N}.
void apply_air_factors(const AirFactors& f, TexelStats& s);

// The law of the sum (quantiles of X given K ≥ 1, in mean sparkles) at mean count N = `count` and
// shape coordinate `coordinate`: the LUT's shape law read bilinearly, times N/(1 − e^{−N}).
void shape_quantiles(const ShapeLaw& law, double count, double coordinate, double q[kQuantileCount]);

// The air directions l, v whose refracted directions are texel (i, j, k)'s cell centre; false
// (and l_z or v_z 0) for a texel beyond the critical cone, which stands for no real pair.
bool texel_air_directions(const BakeConfig& c, int i, int j, int k, double l[3], double v[3]);

class LutSampler {
public:
    explicit LutSampler(Lut lut);
    const Lut& lut() const { return lut_; }

    // The physical statistics at air directions l, v (normal +z) and integer level `level`:
    // trilinear interpolation of the reduced channels in the refracted directions' half/difference
    // angles, with texel centres at the cell centres of the warped axes and clamping at the edges,
    // times the pair's exact air factors; p0 = e^{−N} of the result (what the draw uses), not the
    // interpolated P0 channel; the quantiles from the shape law at that N and the interpolated
    // shape coordinate (shape_quantiles), not the quantile channels.
    TexelStats lookup(const double l[3], const double v[3], int level) const;

    // Texel (level, k, j, i)'s physical statistics at its cell centre and that centre's air
    // directions l, v, its quantile channels as they are; zero statistics (l_z or v_z 0) for a
    // texel beyond the critical cone.
    TexelStats texel(int level, int k, int j, int i, double l[3], double v[3]) const;

    // Continuous level of a pixel footprint of `footprint` mm² on the paint: ½ log₂(Σ/Σ₀), clamped
    // to [0, levels − 1].
    double level_of_footprint(double footprint) const;

    // s₀ (mm) and Σ₀ (mm²) of the base cell: the header's float attributes sparkleBaseTexel and
    // sparkleBaseFootprint, as the shaders read them.
    double base_texel() const;
    double base_footprint() const;

    // The sparkle sum per unit irradiance drawn with one uniform u in (0, 1): with
    // p = 1 − e^{−N}, zero unless u < p; then X = the piecewise-linear quantile function at u/p,
    // and the sum is mean.RGB · X / E[X], E[X] = p · (the sampled mean of the quantiles): exactly
    // mean.RGB on average wherever the channels are interpolated (for u of draw_uniform's 48 bits,
    // down to p ≈ 2⁻⁴⁸).
    static void draw(const TexelStats& stats, double u, double rgb[3]);
    // The pixel's arrival (docs/lut-format.md §8 step 3): with ℓ = level_of_footprint(footprint),
    // k = ⌊ℓ⌋ and f = ℓ − k, the arrivals A_k, A_{k+1} of the cells of levels k and k + 1 holding
    // (x, y) mm (cell (⌊x/s_j⌋, ⌊y/s_j⌋), s_j = base_texel()·2^j), each keyed by the direction cell
    // of `half_object` (the object-space half vector, any length), race:
    // E = min(A_k/(1 − f), A_{k+1}/f), A_k where f = 0. E ~ Exp(1) at every f (the minimum of
    // independent exponentials of rates 1 − f and f) and moves continuously with the footprint:
    // the pixel's sparkles pass from the finer cell's to the coarser's as it grows, without a pop.
    double pixel_arrival(double footprint, double x_mm, double y_mm, const double half_object[3], uint32_t seed) const;

    // The whole recipe for one pixel: the pixel's arrival (pixel_arrival), the lookup at level
    // ⌊ℓ⌋ scaled to the pixel's own footprint, the draw with u = 1 − e^{−E}, and return
    // sum − <L>, per unit irradiance, to be added to the paint's regular luminance:
    // L_pixel = L_paint + E_sun · delta. l, v: local (normal +z) directions to the sun and the eye;
    // half_object: the half vector of the same directions in the object's frame (fixed to the
    // body; world space for a body that does not move).
    void shade(const double l[3], const double v[3], const double half_object[3], double footprint, double x_mm,
               double y_mm, uint32_t seed, double delta[3]) const;

    // Whether the pair (both above the horizon) lies beyond the LUT's angular domain by more than
    // 10⁻³ of an axis, where lookup clamps to the domain's edge; never over the whole hemisphere.
    bool outside_domain(const double l[3], const double v[3]) const;

private:
    // The pair's continuous texel coordinates (θ_h', θ_d', φ_d'), unclamped (texel i at i).
    void coordinates(const double l[3], const double v[3], double coord[3]) const;
    bool beyond_domain(const double coord[3]) const;

    Lut lut_;
    ref_double::SparkleAxes axes_;  // lut_axes of its configuration
};

}  // namespace sparkle
