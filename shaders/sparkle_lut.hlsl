// SPDX-License-Identifier: Apache-2.0
// sparkle_lut.hlsl - the engine recipe of docs/lut-format.md (LUT format version 5) in HLSL (Shader
// Model 5.1 / 6 style); the format's quantile, `method` and `source` channels are informational
// and not needed here. The same recipe as shaders/sparkle_lut.glsl and as the reference consumer,
// host/format/src/consumer.cpp (LutSampler::shade), in float; the functions, structs and constants
// have the same names as in the GLSL include.
//
// This file is an include for a pixel shader. DirectXShaderCompiler (dxc) is not packaged in
// Debian 12, so the project checks it with glslang's HLSL front end (package glslang-tools),
// which compiles HLSL only to SPIR-V, with the harness at the end (tests/test_hlsl.cpp):
//     glslangValidator -D -e spk_test_main -S frag -DSPARKLE_LUT_HLSL_TEST -V -o harness.spv \
//         shaders/sparkle_lut.hlsl && spirv-val harness.spv
// (add -DSPK_LUT_EXACT_FILTER for the exact-filter variant). With dxc it would be
//     dxc -T ps_6_0 -E spk_test_main -DSPARKLE_LUT_HLSL_TEST shaders/sparkle_lut.hlsl
//
// Textures: the ones written by `sparkle export` (the engine-ready export), the layout of
// docs/lut-format.md sec. 7 "Uploading the atlas" and sec. 13: four four-channel float 2D texture
// arrays (Texture2DArray<float4>: DXGI_FORMAT_R32G32B32A32_FLOAT, or R16G16B16A16_FLOAT where the
// export's sparkle_textures.json says "storage": "half") of thetaHRes x thetaDRes texels
// (columns theta_h', rows theta_d') and levels*phiDRes slices, slice = level*phiDRes + k, one mip
// level, holding the reduced statistics (sec. 5), and the shape law spk_law (float, lawRows x
// lawColumns texels, 5 slices):
//     spk_lut[0] = (N, P0, shape coordinate, 0)
//     spk_lut[1] = (mean.R, mean.G, mean.B, 0)
//     spk_lut[2] = (sparkle.R, sparkle.G, sparkle.B, 0)
//     spk_lut[3] = (var.R, var.G, var.B, 0)
//     spk_law slice m = quantiles 4m .. 4m+3 over their conditional mean, m = 0..4
//     spk_light = (tau1, tau2, 0, 0): a Texture2D of lightNodes x 1 texels, float, the light's
//                 transmittances over T(c_l) and T(c_l)^2 at theta_l = 90 deg * (1 - (1 - j / (lightNodes - 1))^2)
// Sampler spk_lut_sampler: linear min and mag filter, no mipmaps (the shader samples with
// SampleLevel(..., 0), so the mip filter does not matter: e.g.
// D3D12_FILTER_MIN_MAG_LINEAR_MIP_POINT), clamp addressing on U and V
// (D3D12_TEXTURE_ADDRESS_MODE_CLAMP). HLSL cannot set sampler state in the shader outside the
// effects framework: the application creates it (or a static sampler in the root signature).
//
// Define SPK_LUT_FLIP_V where an importer puts each layer's top image row at v = 1 (Unity's
// texture convention; the JSON's probes tell, docs/lut-format.md sec. 13).
// Define SPK_LUT_REGISTER (default t0: four consecutive slots t0..t3), SPK_LAW_REGISTER (default t4),
// SPK_LIGHT_REGISTER (default t5)
// and SPK_LUT_SAMPLER_REGISTER (default s0) before including to move them, e.g. `#define SPK_LUT_REGISTER t4, space1`; the
// counterpart of SPK_LUT_BINDING in the GLSL. (Compiled to SPIR-V, register tN / sN become
// Binding N of DescriptorSet `space`, so t0 and s0 collide unless moved here or shifted with
// glslang --shift-sampler-binding / dxc -fvk-s-shift.) Define SPK_LUT_EXACT_FILTER to replace
// the hardware bilinear filter (whose weights most GPUs round to 8 bits) by four Load() taps with
// float weights, as the reference consumer does.
//
// HLSL vs GLSL (kept the same maths):
// - atan2(y, x) is GLSL's atan(y, x) (same argument order); ddx/ddy are dFdx/dFdy;
//   Load() is texelFetch; SampleLevel(s, float3(uv, slice), 0) is texture() without mipmaps
//   (the slice is rounded to the nearest integer and clamped, as in GL).
// - GLSL's ldexp(1.0, k) is spk_pow2(k) here: HLSL's ldexp takes a float exponent and is
//   specified as x * exp2(e) (dxc emits exactly that, with exp2's hardware precision), and
//   glslang 12 translates it to GLSL.std.450 Ldexp with a float exponent, invalid SPIR-V
//   (spirv-val rejects it). spk_pow2 builds 2^k from its bits, exact like GLSL's ldexp.
// - Constant arrays are `static const` with a { } initialiser (GLSL: const float[N](...));
//   structs have no constructors (an initialiser list { } instead).
// - int -> uint: asuint() (the two's-complement bit pattern, as GLSL's uint(int)); float -> int
//   truncates toward zero in both, floor() first where the cell index needs the floor.
// - `frac` is an HLSL intrinsic, so the fraction variable of spk_pixel_arrival is named `fraction`.
// - fxc scopes a for-loop variable to the enclosing block, so loops in one function use
//   distinct names. Dynamic indexing of the texture array needs Shader Model 5.1+; the loops over
//   textures are [unroll]ed, so every index is a constant after inlining.

#ifndef SPARKLE_LUT_HLSL
#define SPARKLE_LUT_HLSL

#define SPK_TEX_NP0 0
#define SPK_TEX_MEAN 1
#define SPK_TEX_SPARKLE 2
#define SPK_TEX_VAR 3
#define SPK_TEX_COUNT 4
#define SPK_QUANTILES 20

#ifndef SPK_LUT_REGISTER
#define SPK_LUT_REGISTER t0
#endif
#ifndef SPK_LUT_SAMPLER_REGISTER
#define SPK_LUT_SAMPLER_REGISTER s0
#endif
#ifndef SPK_LAW_REGISTER
#define SPK_LAW_REGISTER t4
#endif
Texture2DArray<float4> spk_lut[SPK_TEX_COUNT] : register(SPK_LUT_REGISTER);
#ifndef SPK_LIGHT_REGISTER
#define SPK_LIGHT_REGISTER t5
#endif
Texture2DArray<float4> spk_law : register(SPK_LAW_REGISTER);
Texture2D<float4> spk_light : register(SPK_LIGHT_REGISTER);
SamplerState spk_lut_sampler : register(SPK_LUT_SAMPLER_REGISTER);

// The header attributes the recipe needs (docs/lut-format.md, sec. 6 "Header attributes").
struct SpkLutInfo {
    int thetaHRes;        // sparkleThetaHRes
    int thetaDRes;        // sparkleThetaDRes
    int phiDRes;          // sparklePhiDRes
    int levels;           // sparkleLevels
    float baseFootprint;  // sparkleBaseFootprint, Sigma0 in mm^2
    float baseTexel;      // s0 = sqrt(Sigma0) in mm (base-texel in sparkleConfig)
    float resinIndex;     // sparkleResinIndex, n
    float sourceRadius;   // sparkleSourceRadius, the source disk's angular radius in radians
    float thetaHWarp;     // sparkleThetaHWarp, the exponent p of the theta_h' axis
    float thetaHMax;      // sparkleThetaHMax, theta_h' of the axis's last texel (asin(1/n) over the hemisphere)
    float thetaDAirMax;   // sparkleThetaDAirMax, the theta_d' axis's last air angle (pi/2 over the hemisphere)
    int lawRows;          // sparkleShapeRows
    int lawColumns;       // sparkleShapeColumns
    float lawLogNMin;     // sparkleShapeLogNMin
    float lawLogNStep;    // sparkleShapeLogNStep
    float lawCoordinateMin;   // sparkleShapeCoordinateMin
    float lawCoordinateStep;  // sparkleShapeCoordinateStep
    int lightNodes;           // sparkleLightNodes
};

// One texel's statistics, interpolated (docs/lut-format.md, sec. 5 "Channels").
struct SpkStats {
    float count;     // N
    float p0;        // e^-N of the interpolated N (the draw's; the P0 channel holds it at texel centres)
    float3 mean;     // <L>/E, sr^-1
    float3 sparkle;  // <L_1>/E, sr^-1
    float3 var;      // variance of the sum / E^2, sr^-2
    float q[SPK_QUANTILES];  // quantiles of the sum given K >= 1, in mean sparkles
    bool outsideDomain;      // beyond a scene-cut LUT's angles: the statistics at its edge (docs sec. 3)
    float shape;             // the shape coordinate (the law's second axis), for spk_law_quantiles
};

// docs/lut-format.md, sec. 5 "Channels", quantile probability levels (= sparkleQuantileLevels).
static const float SPK_QUANTILE_LEVELS[SPK_QUANTILES] = {
    0.0001, 0.001, 0.01, 0.03, 0.06, 0.1, 0.15, 0.2, 0.3, 0.4,
    0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.98, 0.995, 0.999, 0.9999};

static const float SPK_PI = 3.14159265358979323846;

// docs/lut-format.md, sec. 4 "Angles", step 1: an orthonormal frame (t, b, n) around the paint
// normal (Duff et al. 2017). Any tangent works: the model is isotropic.
float3 spk_to_local(float3 n, float3 w) {
    float sgn = n.z >= 0.0 ? 1.0 : -1.0;
    float a = -1.0 / (sgn + n.z);
    float c = n.x * n.y * a;
    float3 t = float3(1.0 + sgn * n.x * n.x * a, sgn * c, -sgn * n.x);
    float3 b = float3(c, sgn + n.y * n.y * a, -n.y);
    return float3(dot(t, w), dot(b, w), dot(n, w));
}

// docs/lut-format.md, sec. 4 "Angles", step 2: the refracted direction in the resin of a unit air
// direction w above the horizon (the azimuth kept, the tangential part divided by n).
float3 spk_refract_in(float n, float3 w) {
    float2 t = w.xy / n;
    return float3(t, sqrt(max(1.0 - dot(t, t), 0.0)));
}

// docs/lut-format.md, sec. 4 "Angles", steps 3-5: (theta_h, theta_d, phi_d) of unit l, v (the
// refracted directions) in the local frame (normal +z); phi_d folded to [0, pi]. Same as half_diff_angles() in consumer.cpp;
// theta_d by atan2 instead of acos(d.z), the same angle without float loss near theta_d = 0.
// HLSL atan2(y, x) = GLSL atan(y, x).
// The cosines and sines of phi_h and theta_h from h itself, sin(theta_d) from d (.w), not
// through atan2 and back (as the GLSL).
float4 spk_half_diff(float3 l, float3 v) {
    float3 h = normalize(l + v);
    float r = length(h.xy);
    float c = r > 0.0 ? h.x / r : 1.0, s = r > 0.0 ? h.y / r : 0.0;  // phi_h = atan2(h.y, h.x)
    float x = c * l.x + s * l.y, y = -s * l.x + c * l.y, z = l.z;
    float ct = h.z, st = r;  // theta_h = atan2(r, h.z)
    float dx = ct * x - st * z, dz = st * x + ct * z;
    float sd = length(float2(dx, y));
    return float4(atan2(r, h.z), atan2(sd, dz), abs(atan2(y, dx)), sd);
}
float3 spk_half_diff_angles(float3 l, float3 v) {
    return spk_half_diff(l, v).xyz;
}

// docs/lut-format.md, sec. 8 "Recipe", step 5 (and sec. 7): bilinear inside one slice of texture t
// of res texels; uv are the normalised coordinates (c + 0.5)/res of the continuous texel
// coordinates c (texel i at c = i). spk_fetch_law: the same in the shape law.
float4 spk_bilinear(float4 a, float4 b, float4 c, float4 d, float2 f) {
    return (a * (1.0 - f.x) + b * f.x) * (1.0 - f.y) + (c * (1.0 - f.x) + d * f.x) * f.y;
}
float4 spk_fetch_layer(int t, float2 uv, int layer, int2 res) {
#ifdef SPK_LUT_EXACT_FILTER
    // The same clamp-and-lerp as LutSampler::lookup: coordinate uv*res - 1/2, clamped to [0, res - 1].
    float2 x = clamp(uv * (float2)res - 0.5, float2(0.0, 0.0), (float2)res - 1.0);
    int2 lo = min((int2)x, res - 1);
    int2 hi = min(lo + 1, res - 1);
    return spk_bilinear(spk_lut[t].Load(int4(lo.x, lo.y, layer, 0)), spk_lut[t].Load(int4(hi.x, lo.y, layer, 0)),
                        spk_lut[t].Load(int4(lo.x, hi.y, layer, 0)), spk_lut[t].Load(int4(hi.x, hi.y, layer, 0)),
                        x - (float2)lo);
#else
    return spk_lut[t].SampleLevel(spk_lut_sampler, float3(uv, (float)layer), 0.0);
#endif
}
float4 spk_fetch_law(float2 uv, int layer, int2 res) {
#ifdef SPK_LUT_EXACT_FILTER
    float2 x = clamp(uv * (float2)res - 0.5, float2(0.0, 0.0), (float2)res - 1.0);
    int2 lo = min((int2)x, res - 1);
    int2 hi = min(lo + 1, res - 1);
    return spk_bilinear(spk_law.Load(int4(lo.x, lo.y, layer, 0)), spk_law.Load(int4(hi.x, lo.y, layer, 0)),
                        spk_law.Load(int4(lo.x, hi.y, layer, 0)), spk_law.Load(int4(hi.x, hi.y, layer, 0)),
                        x - (float2)lo);
#else
    return spk_law.SampleLevel(spk_lut_sampler, float3(uv, (float)layer), 0.0);
#endif
}

// docs/lut-format.md, sec. 8 "Recipe", step 7: the source's visible cosine, the irradiance per unit
// radiance of a uniform disk of angular radius rho (sin^2 rho = sin2_rho) centred at cos_theta from
// the normal, counting its part above the horizon only, over the disk's pi sin^2 rho; cos_theta
// where the disk is wholly above the horizon. As spk_source_cosine in kernels/sparkle_model.h.
float spk_source_cosine(float sin2_rho, float cos_theta) {
    cos_theta = clamp(cos_theta, -1.0, 1.0);
    if (!(sin2_rho > 0.0)) return max(cos_theta, 0.0);
    if (cos_theta * cos_theta >= sin2_rho) return max(cos_theta, 0.0);
    float sin_theta = sqrt(1.0 - cos_theta * cos_theta);
    float x = sqrt(max(1.0 / sin2_rho - 1.0, 0.0));
    float y = clamp(-x * cos_theta / max(sin_theta, 1e-30), -1.0, 1.0);
    float root = sin_theta * sqrt(1.0 - y * y);
    float e = (cos_theta * acos(y) - x * root) * sin2_rho + atan2(root, x);
    return max(e, 0.0) / (SPK_PI * sin2_rho);
}

// docs/lut-format.md, sec. 5: Fresnel transmittance from air into the resin at air cosine cos_i
// (unpolarised), as spk_transmittance in kernels/sparkle_model.h.
float spk_transmittance(float n, float cos_i) {
    float sin2_t = (1.0 - cos_i * cos_i) / (n * n);
    float cos_t = sqrt(max(1.0 - sin2_t, 0.0));
    float rs = (cos_i - n * cos_t) / (cos_i + n * cos_t);
    float rp = (n * cos_i - cos_t) / (n * cos_i + cos_t);
    return 1.0 - 0.5 * (rs * rs + rp * rp);
}

// docs/lut-format.md, sec. 5: the light table at cos_l, (tau1 / T(c_l), tau2 / T(c_l)^2), linear
// in x = 1 - sqrt(1 - theta_l / 90 deg) between its nodes. As light_transmittances() in consumer.cpp.
float2 spk_light_transmittances(SpkLutInfo info, float cos_l) {
    float c = clamp(cos_l, 0.0, 1.0);
    float theta = atan2(sqrt(max(1.0 - c * c, 0.0)), c);  // acos(c)
    float x = (1.0 - sqrt(1.0 - clamp(theta / (0.5 * SPK_PI), 0.0, 1.0))) * (float)(info.lightNodes - 1);
#ifdef SPK_LUT_EXACT_FILTER
    int j0 = min((int)x, info.lightNodes - 2);
    float f = x - (float)j0;
    return lerp(spk_light.Load(int3(j0, 0, 0)).xy, spk_light.Load(int3(j0 + 1, 0, 0)).xy, f);
#else
    return spk_light.SampleLevel(spk_lut_sampler, float2((x + 0.5) / (float)info.lightNodes, 0.5), 0.0).xy;
#endif
}

// docs/lut-format.md, sec. 8 "Recipe", step 5: the law of the sum at the pixel's own N and shape
// coordinate: the shape law bilinear in (ln N, coordinate), clamped to its rows and columns, times
// the conditional mean N / (1 - e^-N). As shape_quantiles() in consumer.cpp.
void spk_law_quantiles(SpkLutInfo info, float count, float coordinate, out float q[SPK_QUANTILES]) {
    float x = clamp((log(max(count, 1e-30)) - info.lawLogNMin) / info.lawLogNStep, 0.0, (float)(info.lawRows - 1));
    float y = info.lawColumns > 1
                  ? clamp((coordinate - info.lawCoordinateMin) / info.lawCoordinateStep, 0.0,
                          (float)(info.lawColumns - 1))
                  : 0.0;
    int2 res = int2(info.lawRows, info.lawColumns);
    float2 uv = (float2(x, y) + 0.5) / (float2)res;
    // N / (1 - e^-N), by its series below 1e-3, where float cancels
    float conditional = count < 1e-3 ? 1.0 + count * (0.5 + count / 12.0) : count / (1.0 - exp(-count));
    [unroll] for (int m = 0; m < 5; ++m) {
        float4 t = spk_fetch_law(uv, m, res) * conditional;
        q[4 * m] = t.x;
        q[4 * m + 1] = t.y;
        q[4 * m + 2] = t.z;
        q[4 * m + 3] = t.w;
    }
}

// docs/lut-format.md, sec. 8 "Recipe", step 5: trilinear lookup at integer level `level` of the
// reduced statistics in the refracted directions' angles (hardware bilinear in (theta_h', theta_d')
// inside a slice, a lerp between the two phi_d' slices), times the pair's air factors; the law of
// the sum from spk_law. l, v in the local frame; zero statistics (P0 = 1) when either is below the
// horizon.
SpkStats spk_lookup(SpkLutInfo info, float3 l, float3 v, int level) {
    SpkStats s;
    s.count = 0.0;
    s.p0 = 1.0;
    s.mean = s.sparkle = s.var = float3(0.0, 0.0, 0.0);
    [unroll] for (int i = 0; i < SPK_QUANTILES; ++i) s.q[i] = 0.0;
    s.outsideDomain = false;
    s.shape = 0.0;
    if (l.z <= 0.0 || v.z <= 0.0) return s;
    float n = info.resinIndex;
    float4 a = spk_half_diff(spk_refract_in(n, l), spk_refract_in(n, v));
    // Continuous texel coordinates (docs sec. 3 "Axes"), then normalised: (c + 1/2)/res. asin by
    // atan2, as the GLSL (an approximate asin moved theta_h' near the critical cone).
    int2 res = int2(info.thetaHRes, info.thetaDRes);
    float sd = min(1.0, n * a.w);  // sin(theta_d')
    float2 c = float2(pow(a.x / info.thetaHMax, 1.0 / info.thetaHWarp),
                      atan2(sd, sqrt(max(1.0 - sd * sd, 0.0))) / info.thetaDAirMax) *
               (float2)(res - 1);
    // Beyond the last texel by more than 1e-3 of the axis (float atan may be thousands of ulp off):
    // a pair outside a scene-cut LUT's domain, as LutSampler::outside_domain decides it.
    s.outsideDomain = any(c > (float2)(res - 1) * 1.001);
    float2 uv = (c + 0.5) / (float2)res;
#ifdef SPK_LUT_FLIP_V
    uv.y = 1.0 - uv.y;  // an importer that put each layer's top row at v = 1 (docs/lut-format.md sec. 13)
#endif
    float kx = clamp(a.z / SPK_PI * (float)(info.phiDRes - 1), 0.0, (float)(info.phiDRes - 1));
    int k0 = min((int)kx, info.phiDRes - 1);
    int k1 = min(k0 + 1, info.phiDRes - 1);
    float f = kx - (float)k0;
    level = clamp(level, 0, info.levels - 1);
    int layer0 = level * info.phiDRes + k0, layer1 = level * info.phiDRes + k1;
    float4 tex[SPK_TEX_COUNT];
    [unroll] for (int t = 0; t < SPK_TEX_COUNT; ++t)
        tex[t] = spk_fetch_layer(t, uv, layer0, res) * (1.0 - f) +
                 spk_fetch_layer(t, uv, layer1, res) * f;
    // The air factors (docs sec. 5), exact at this pixel.
    float sin_rho = sin(info.sourceRadius);
    float light = spk_source_cosine(sin_rho * sin_rho, l.z);
    float t_l = spk_transmittance(n, light);
    float2 tau = spk_light_transmittances(info, l.z) * float2(t_l, t_l * t_l);
    float t_v = spk_transmittance(n, v.z);
    float t_lv = tau.x * t_v, t2_lv = tau.y * t_v * t_v;
    if (!(light > 0.0)) return s;
    s.count = tex[SPK_TEX_NP0].x * light;
    s.p0 = exp(-s.count);  // e^-N of the interpolated N, as spk_draw uses (not the P0 channel interpolated)
    s.mean = tex[SPK_TEX_MEAN].xyz * t_lv;
    s.sparkle = tex[SPK_TEX_SPARKLE].xyz * (t_lv / light);
    s.var = tex[SPK_TEX_VAR].xyz * (t2_lv / light);
    s.shape = tex[SPK_TEX_NP0].z;
    spk_law_quantiles(info, s.count, s.shape, s.q);
    return s;
}

// docs/lut-format.md, sec. 8 "Recipe", step 1: the pixel's footprint Sigma on the paint in mm^2,
// from the screen derivatives of the shading point p_mm (object-space position in mm). Pixel
// shaders only.
float spk_pixel_footprint(float3 p_mm) {
    return length(cross(ddx(p_mm), ddy(p_mm)));
}

// docs/lut-format.md, sec. 8 "Recipe", step 2: continuous level 1/2*log2(Sigma/Sigma0), clamped to
// [0, levels - 1].
float spk_level_of_footprint(SpkLutInfo info, float footprint) {
    float level = 0.5 * log2(max(footprint, 1e-30) / info.baseFootprint);
    return clamp(level, 0.0, (float)(info.levels - 1));
}

// docs/lut-format.md, sec. 8 "Recipe", step 4: lowbias32 (C. Wellons), as hash32() in consumer.cpp.
uint spk_hash32(uint x) {
    x ^= x >> 16u;
    x *= 0x7feb352du;
    x ^= x >> 15u;
    x *= 0x846ca68bu;
    x ^= x >> 16u;
    return x;
}

// docs/lut-format.md, sec. 8 "Recipe", step 4: the hash chain seed ^ 0x6a09e667 -> level -> x -> y
// of cell_hash() (the offset keeps the all-zero input off spk_hash32's fixed point 0).
// asuint(int) is the two's-complement bit pattern, as uint(int) in GLSL.
uint spk_cell_hash(int2 cell, uint level, uint seed) {
    uint h = spk_hash32(seed ^ 0x6a09e667u);
    h = spk_hash32(h ^ level);
    h = spk_hash32(h ^ asuint(cell.x));
    h = spk_hash32(h ^ asuint(cell.y));
    return h;
}

// docs/lut-format.md, sec. 8 "Recipe", step 4: the draw's uniform of hash h in two float-exact
// parts, (coarse, fine) = (h >> 8, ((h' >> 8) + 0.5)*2^-24) with h' = spk_hash32(h ^ 0x3c6ef372):
// u = (coarse + fine)*2^-24 has 48 bits, so that a sparkle is present with probability p down to
// p ~ 2^-48 (a 24-bit u made the draw's mean 80 percent too high at N = 1e-7). As draw_uniform().
float2 spk_hash_uniform(uint h) {
    return float2((float)(h >> 8u), ((float)(spk_hash32(h ^ 0x3c6ef372u) >> 8u) + 0.5) * (1.0 / 16777216.0));
}
float2 spk_draw_uniform(int2 cell, uint level, uint seed) { return spk_hash_uniform(spk_cell_hash(cell, level, seed)); }

// docs/lut-format.md, sec. 8 "Recipe", step 4: the direction key. The lattice cell of the
// object-space half vector h (side a = 1.1780972 * rho = 3*pi/8 * rho in float, rho the source's angular radius), offset per
// surface cell by o_i = ((spk_hash32(h_cell ^ K_i) >> 8) + 0.5)*2^-24: d = floor(h / a + o). As
// direction_lattice() in consumer.cpp.
int3 spk_direction_lattice(uint cellHash, float3 halfObject, float side) {
    float3 o = float3((float)(spk_hash32(cellHash ^ 0xa54ff53au) >> 8u), (float)(spk_hash32(cellHash ^ 0x510e527fu) >> 8u),
                      (float)(spk_hash32(cellHash ^ 0x9b05688cu) >> 8u));
    o = (o + 0.5) * (1.0 / 16777216.0);
    // A squared length outside (1e-30, 1e30), zero or not finite included (no pair above the
    // surface has one), keys the lattice's cell floor(o) = 0, as the consumer.
    float len2 = dot(halfObject, halfObject);
    bool usable = len2 > 1e-30 && len2 < 1e30;
    return (int3)floor((usable ? halfObject * rsqrt(len2) / side : float3(0.0, 0.0, 0.0)) + o);
}
uint spk_direction_keyed_hash(uint cellHash, int3 d) {
    uint h = spk_hash32(cellHash ^ asuint(d.x));
    h = spk_hash32(h ^ asuint(d.y));
    return spk_hash32(h ^ asuint(d.z));
}

// The arrival E = -ln(1 - u) ~ Exp(1) of the 48-bit uniform (coarse, fine): the series
// u + u^2/2 + ... + u^6/6 below 0.05 (GLSL's log may be 2^-21 off near 1, 5e-4 of E at u = 1e-3),
// else -ln of 1 - u formed as ((2^24 - coarse) - fine)*2^-24, never 0. As arrival_float().
float spk_arrival(float2 u) {
    float x = (u.x + u.y) * (1.0 / 16777216.0);
    if (x < 0.05) return x * (1.0 + x * (0.5 + x * (1.0 / 3.0 + x * (0.25 + x * (0.2 + x / 6.0)))));
    return -log(((16777216.0 - u.x) - u.y) * (1.0 / 16777216.0));
}

// 2^e, exact, for e in [-126, 127] (a level index or one more): GLSL's ldexp(1.0, e). Not HLSL's
// ldexp: see the header comment.
float spk_pow2(int e) {
    return asfloat((uint)(e + 127) << 23u);
}

// docs/lut-format.md, sec. 8 "Recipe", step 3: the pixel's arrival. k = floor(level), f =
// level - k; the arrivals A_k, A_k+1 of the cells of levels k and k + 1 holding pos_mm, each keyed
// by the direction cell of halfObject, race: E = min(A_k / (1 - f), A_k+1 / f) (A_k where f = 0 or
// at the last level). E ~ Exp(1) at every f and moves continuously with the footprint: the
// pixel's sparkles pass from the finer cell's to the coarser's without a pop.
float spk_level_arrival(SpkLutInfo info, int j, float2 pos_mm, float3 halfObject, uint seed) {
    uint h = spk_cell_hash((int2)floor(pos_mm / (info.baseTexel * spk_pow2(j))), (uint)j, seed);
    int3 d = spk_direction_lattice(h, halfObject, 1.1780972 * info.sourceRadius);
    return spk_arrival(spk_hash_uniform(spk_direction_keyed_hash(h, d)));
}
float spk_pixel_arrival(SpkLutInfo info, float level, float2 pos_mm, float3 halfObject, uint seed) {
    int k = (int)floor(level);
    float fraction = level - (float)k;  // `frac` is an HLSL intrinsic
    float fine = spk_level_arrival(info, k, pos_mm, halfObject, seed);
    if (!(fraction > 0.0) || k + 1 >= info.levels) return fine;
    return min(fine / (1.0 - fraction), spk_level_arrival(info, k + 1, pos_mm, halfObject, seed) / fraction);
}

// docs/lut-format.md, sec. 8 "Recipe", step 6: the mean of the piecewise-linear quantile function
// (constant below the first and above the last level), as spk_sampled_mean in sparkle_model.h.
float spk_sampled_mean(float q[SPK_QUANTILES]) {
    float m = q[0] * SPK_QUANTILE_LEVELS[0] +
              q[SPK_QUANTILES - 1] * (1.0 - SPK_QUANTILE_LEVELS[SPK_QUANTILES - 1]);
    [unroll] for (int i = 0; i + 1 < SPK_QUANTILES; ++i)
        m += 0.5 * (SPK_QUANTILE_LEVELS[i + 1] - SPK_QUANTILE_LEVELS[i]) * (q[i] + q[i + 1]);
    return m;
}

// 1 - exp(-x) for x >= 0: the series x - x^2/2 + ... - x^6/720 below 0.05 (exp may be 3 + 2|x| ulp
// off, 4e-4 of the difference at x = 1e-3), else 1 - exp(-x).
float spk_one_minus_exp(float x) {
    if (x < 0.05) return x * (1.0 - x * (0.5 - x * (1.0 / 6.0 - x * (1.0 / 24.0 - x * (1.0 / 120.0 - x / 720.0)))));
    return 1.0 - exp(-x);
}

// docs/lut-format.md, sec. 8 "Recipe", step 6: the sum per unit irradiance for the pixel's
// arrival E. 0 unless E < N; then u = 1 - exp(-E) and p = 1 - exp(-N) (spk_one_minus_exp), X the
// piecewise-linear quantile function at w = min(u / p, 1); the sum is mean.RGB * X / E[X] with
// E[X] = p * spk_sampled_mean(q).
float3 spk_draw(SpkStats s, float arrival) {
    if (!(arrival < s.count)) return float3(0.0, 0.0, 0.0);
    float p = spk_one_minus_exp(s.count), u = spk_one_minus_exp(arrival);
    float w = min(u / p, 1.0);  // u < p but for rounding
    float x;
    if (w <= SPK_QUANTILE_LEVELS[0]) {
        x = s.q[0];
    } else if (w >= SPK_QUANTILE_LEVELS[SPK_QUANTILES - 1]) {
        x = s.q[SPK_QUANTILES - 1];
    } else {
        int i = 0;  // the last level <= w
        [loop] while (i < SPK_QUANTILES - 2 && SPK_QUANTILE_LEVELS[i + 1] <= w) ++i;
        float f = (w - SPK_QUANTILE_LEVELS[i]) / (SPK_QUANTILE_LEVELS[i + 1] - SPK_QUANTILE_LEVELS[i]);
        x = s.q[i] + f * (s.q[i + 1] - s.q[i]);
    }
    float mean_x = p * spk_sampled_mean(s.q);
    return mean_x > 0.0 ? s.mean * (x / mean_x) : float3(0.0, 0.0, 0.0);
}

// docs/lut-format.md, sec. 8 "Recipe", step 7: the irradiance per unit radiance of a disk source of
// angular radius `radius` (radians) centred at cos(theta) = cos_theta from the normal, counting its
// part above the horizon only: the E the LUT is per. As source_irradiance() in consumer.cpp.
float spk_source_irradiance(float radius, float cos_theta) {
    float s2 = sin(radius) * sin(radius);
    return SPK_PI * s2 * spk_source_cosine(s2, cos_theta);
}

// docs/lut-format.md, sec. 8 "Recipe", steps 2-7 for one pixel: returns delta = drawn sum - mean,
// per unit irradiance; the pixel is L_pixel = L_paint + E*delta (step 7). l, v: unit vectors toward
// the sun and the eye in the local frame (spk_to_local); halfObject: the sum of the same two unit
// vectors in the object's frame (fixed to the body; any length); footprint: Sigma in mm^2; pos_mm:
// the surface position in mm; seed: a per-paint seed (any value, 0 included: the chain starts from
// seed ^ 0x6a09e667, docs/lut-format.md sec. 11).
float3 spk_shade(SpkLutInfo info, float3 l, float3 v, float3 halfObject, float footprint, float2 pos_mm, uint seed) {
    float level = spk_level_of_footprint(info, footprint);
    float arrival = spk_pixel_arrival(info, level, pos_mm, halfObject, seed);
    // Any level's texels give the same law once scaled to the pixel's footprint; floor(level)'s.
    int k = (int)floor(level);
    SpkStats s = spk_lookup(info, l, v, k);
    // Step 5: the law of the pixel's own footprint, not of the level's cell: N scales with
    // Sigma / Sigma_k (Sigma_k = Sigma0 * 4^k), one sparkle's share and the variance of the
    // pixel's mean with Sigma_k / Sigma, the shape law is read at the scaled N.
    float scale = footprint / (info.baseFootprint * spk_pow2(2 * k));
    s.count *= scale;
    s.p0 = exp(-s.count);
    if (scale > 0.0) {
        s.sparkle /= scale;
        s.var /= scale;
    }
    spk_law_quantiles(info, s.count, s.shape, s.q);
    return spk_draw(s, arrival) - s.mean;
}

#ifdef SPARKLE_LUT_HLSL_TEST
// Compile-only harness, entry point spk_test_main. Output SV_Target1 is a bit mask of the known
// answers of docs/lut-format.md (sec. 9 "Known answers") that spk_cell_hash, spk_draw_uniform and
// spk_direction_keyed_hash get wrong; all inputs are constants, so an optimiser folds it
// (tests/test_hlsl.cpp checks the folded value is 0).

// x, y, level, seed -> h >> 8 (the uniform is (that + 0.5) / 2^24).
#define SPK_TEST_KNOWN(bit, x, y, level, seed, bits24)                                            \
    if ((spk_cell_hash(int2(x, y), level, seed) >> 8u) != bits24) mask |= 1u << bit;

// x, y, level, seed -> h' >> 8 of the draw uniform's fine part (docs/lut-format.md sec. 9).
#define SPK_TEST_FINE(bit, cx, cy, level, seed, fine24)                                             \
    if (spk_draw_uniform(int2(cx, cy), level, seed).x != (float)(spk_cell_hash(int2(cx, cy), level, seed) >> 8u) ||  \
        spk_draw_uniform(int2(cx, cy), level, seed).y != ((float)(fine24) + 0.5) / 16777216.0)         \
        mask |= 1u << bit;

// x, y, level, seed, d -> g >> 8 of the direction-keyed hash and g' >> 8 of its uniform's fine part
// (docs/lut-format.md sec. 9, the second table).
#define SPK_TEST_KEYED(bit, cx, cy, level, seed, dx, dy, dz, keyed24, fine24)                            \
    if ((spk_direction_keyed_hash(spk_cell_hash(int2(cx, cy), level, seed), int3(dx, dy, dz)) >> 8u) != keyed24 || \
        spk_hash_uniform(spk_direction_keyed_hash(spk_cell_hash(int2(cx, cy), level, seed), int3(dx, dy, dz))).y !=   \
            ((float)(fine24) + 0.5) / 16777216.0)                                                        \
        mask |= 1u << bit;

void spk_test_main(float3 spk_test_position_mm : TEXCOORD0,  // object-space position, mm
                   float2 spk_test_surface_mm : TEXCOORD1,   // surface parameterisation, mm
                   float3 spk_test_normal : TEXCOORD2,
                   float3 spk_test_to_sun : TEXCOORD3,
                   float3 spk_test_to_eye : TEXCOORD4,
                   out float4 spk_test_color : SV_Target0,
                   out uint spk_test_hash_mismatch : SV_Target1) {
    uint mask = 0u;
    SPK_TEST_KNOWN(0u, 0, 0, 0u, 0x00000000u, 14690596u)
    SPK_TEST_KNOWN(1u, 1, 0, 0u, 0x00000000u, 15923816u)
    SPK_TEST_KNOWN(2u, 0, 1, 0u, 0x00000000u, 12376597u)
    SPK_TEST_KNOWN(3u, -1, -1, 0u, 0x00000000u, 14684938u)
    SPK_TEST_KNOWN(4u, 12345, -6789, 3u, 0x00000007u, 11199217u)
    SPK_TEST_KNOWN(5u, -2147483647 - 1, 2147483647, 9u, 0xffffffffu, 4941368u)
    SPK_TEST_KNOWN(6u, 42, 17, 1u, 0x9e3779beu, 6127079u)
    SPK_TEST_KNOWN(7u, 1000, 2000, 5u, 0x075bcd15u, 5512490u)
    SPK_TEST_FINE(8u, 0, 0, 0u, 0x00000000u, 8596083u)
    SPK_TEST_FINE(9u, 1, 0, 0u, 0x00000000u, 9112418u)
    SPK_TEST_FINE(10u, 0, 1, 0u, 0x00000000u, 11475310u)
    SPK_TEST_FINE(11u, -1, -1, 0u, 0x00000000u, 12095344u)
    SPK_TEST_FINE(12u, 12345, -6789, 3u, 0x00000007u, 1378415u)
    SPK_TEST_FINE(13u, -2147483647 - 1, 2147483647, 9u, 0xffffffffu, 6314738u)
    SPK_TEST_FINE(14u, 42, 17, 1u, 0x9e3779beu, 11167697u)
    SPK_TEST_FINE(15u, 1000, 2000, 5u, 0x075bcd15u, 6714746u)
    SPK_TEST_KEYED(16u, 0, 0, 0u, 0x00000000u, 0, 0, 0, 9078484u, 2362157u)
    SPK_TEST_KEYED(17u, 1, 0, 0u, 0x00000000u, 1, 0, 0, 6346635u, 13156114u)
    SPK_TEST_KEYED(18u, 0, 1, 0u, 0x00000000u, 0, 1, 0, 5272536u, 14917440u)
    SPK_TEST_KEYED(19u, -1, -1, 0u, 0x00000000u, 0, 0, 1, 3683571u, 14863619u)
    SPK_TEST_KEYED(20u, 12345, -6789, 3u, 0x00000007u, -1, -1, -1, 11932701u, 5938358u)
    SPK_TEST_KEYED(21u, -2147483647 - 1, 2147483647, 9u, 0xffffffffu, -2147483647 - 1, 2147483647, 0, 1398452u, 5715359u)
    SPK_TEST_KEYED(22u, 42, 17, 1u, 0x9e3779beu, 123, -456, 789, 16379225u, 1549254u)
    SPK_TEST_KEYED(23u, 1000, 2000, 5u, 0x075bcd15u, 42, 17, -5, 9038325u, 2789008u)

    spk_test_hash_mismatch = mask;

    SpkLutInfo info = {64, 16, 8, 10, 0.01, 0.1, 1.5, 0.0046, 1.0, 0.7297, 1.5708, 200, 9, -9.21, 0.12, 0.0, 0.22, 181};
    float3 n = normalize(spk_test_normal);
    float3 l = spk_to_local(n, normalize(spk_test_to_sun));
    float3 v = spk_to_local(n, normalize(spk_test_to_eye));
    float footprint = spk_pixel_footprint(spk_test_position_mm);
    float3 delta = spk_shade(info, l, v, normalize(spk_test_to_sun) + normalize(spk_test_to_eye), footprint,
                             spk_test_surface_mm, 7u);
    float irradiance = 1.0e5 * max(l.z, 0.0);          // E of the sun at this point, lx
    float3 paint = float3(0.1, 0.1, 0.1) * irradiance;  // L_paint, which contains E*mean
    spk_test_color = float4(paint + irradiance * delta, spk_source_irradiance(0.0046, l.z));
}
#endif  // SPARKLE_LUT_HLSL_TEST

#endif  // SPARKLE_LUT_HLSL
